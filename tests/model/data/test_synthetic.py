"""The synthetic data CLI and the sequence file format (issue 3, §4)."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from model.data.sequence_io import MotionSequence, load_sequence, load_split, save_sequence
from model.data.synthetic import main

FAST = ["--min-seconds", "4", "--max-seconds", "5", "--quiet"]


def _digests(folder: Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_the_same_seed_writes_identical_files_with_any_number_of_workers(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["--out", str(a), "--sequences", "3", "--seed", "5", "--workers", "1", *FAST]) == 0
    assert main(["--out", str(b), "--sequences", "3", "--seed", "5", "--workers", "2", *FAST]) == 0
    da, db = _digests(a), _digests(b)
    assert len([k for k in da if k.endswith(".npz")]) == 3
    assert da == db


def test_another_seed_gives_other_scenes_and_motion(tmp_path):
    main(["--out", str(tmp_path / "a"), "--sequences", "1", "--seed", "1", "--workers", "1", *FAST])
    main(["--out", str(tmp_path / "b"), "--sequences", "1", "--seed", "2", "--workers", "1", *FAST])
    x = load_split(tmp_path / "a", "train")[0]
    y = load_split(tmp_path / "b", "train")[0]
    assert x.joints.shape != y.joints.shape or not np.allclose(x.joints, y.joints)


def test_train_and_test_splits_hold_different_scenes(tmp_path):
    out = tmp_path / "d"
    main(["--out", str(out), "--sequences", "4", "--per-scene", "2", "--test-every", "2", "--workers", "2", *FAST])
    train, test = load_split(out, "train"), load_split(out, "test")
    assert len(train) == 2 and len(test) == 2                     # scene 0 -> train, scene 1 -> test
    assert {s.scene_id for s in train}.isdisjoint({s.scene_id for s in test})
    index = json.loads((out / "index.json").read_text())
    assert index["splits"]["train"]["scenes"] == 1 and index["splits"]["test"]["scenes"] == 1
    assert index["splits"]["train"]["windows"] == sum((s.frames - 90) // 5 + 1 for s in train)


def test_generated_files_hold_the_documented_arrays(tmp_path):
    main(["--out", str(tmp_path), "--sequences", "1", "--workers", "1", *FAST])
    path = next((tmp_path / "train").glob("*.npz"))
    with np.load(path) as f:
        assert f["joints"].dtype == np.float32 and f["joints"].shape[1:] == (22, 3)
        assert f["scene_points"].dtype == np.float32 and f["scene_points"].shape[1] == 3
        assert str(f["skeleton"]) == "smplx22" and float(f["fps"]) == 30.0 and str(f["scene_id"])
        assert f["contact_joint_point"].shape == f["joints"].shape[:2]
        assert f["behaviour"].shape == f["joints"].shape[:1]
        assert list(f["behaviour_names"]) == ["idle", "walk", "stairs", "sit", "step_up", "touch"]
        assert f["solid_boxes"].shape[1] == 6 and len(f["solid_kinds"]) == len(f["solid_boxes"])
        frames = len(f["joints"])
    assert 4 * 30 <= frames <= 5 * 30


def test_scene_points_are_about_2_cm_apart_near_the_path(tmp_path):
    main(["--out", str(tmp_path), "--sequences", "1", "--workers", "1", *FAST])
    seq = load_split(tmp_path, "train")[0]
    floor = seq.scene_points[np.abs(seq.scene_points[:, 2]) < 1e-4]      # the ground floor, z = 0
    lo = floor[:, :2].min(0) + 0.5
    patch = floor[np.all((floor[:, :2] >= lo) & (floor[:, :2] <= lo + 0.5), 1)]
    assert 0.5 * 2500 * 0.25 < len(patch) <= 1.05 * 2500 * 0.25          # ~2500 per square metre
    # Kept only near the pelvis path (2.5 m crop radius, plus the generator's safety margin).
    root = seq.joints[:, 0]
    d = np.min([np.linalg.norm(seq.scene_points - r, axis=1) for r in root], axis=0)
    assert d.max() <= 2.5 + 0.36 and d.min() < 1.2


def test_a_saved_sequence_reads_back_unchanged(tmp_path):
    rng = np.random.default_rng(0)
    seq = MotionSequence(joints=rng.normal(size=(40, 22, 3)), scene_points=rng.normal(size=(100, 3)),
                         skeleton="smplx22", fps=30.0, scene_id="kitchen", name="take1",
                         contact_joint_point=rng.integers(-1, 100, (40, 22)), behaviour=rng.integers(0, 6, 40),
                         behaviour_names=("idle", "walk", "stairs", "sit", "step_up", "touch"))
    save_sequence(tmp_path / "s.npz", seq)
    back = load_sequence(tmp_path / "s.npz")
    assert back.joints.dtype == np.float32 and np.array_equal(back.joints, seq.joints)
    assert np.array_equal(back.scene_points, seq.scene_points)
    assert np.array_equal(back.contact_joint_point, seq.contact_joint_point)
    assert np.array_equal(back.behaviour, seq.behaviour) and back.behaviour_names == seq.behaviour_names
    assert (back.skeleton, back.fps, back.scene_id, back.name) == ("smplx22", 30.0, "kitchen", "take1")
