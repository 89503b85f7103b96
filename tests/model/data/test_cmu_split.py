"""The committed CMU split: the rule, whole people on one side, every split's motion types, the hashes,
and the sequence files of each split (the real-clip parts skip without ../shared/data/cmu)."""
from __future__ import annotations

import json
from collections import defaultdict

import numpy as np
import pytest

from model.data import cmu as cmu_data
from model.data.sequence_io import load_sequence, load_split
from model.skeleton import SMPLX22


@pytest.fixture(scope="module")
def split():
    return cmu_data.read_split()


def test_subject_01_is_split_by_trial_and_every_other_subject_is_whole_on_one_side(split):
    sides = defaultdict(set)
    for clip, e in split["clips"].items():
        subject, trial = clip.split("_")
        assert e["split"] == cmu_data.assign_split(subject, int(trial))
        if subject == "01":
            want = "train" if int(trial) <= 10 else "val" if int(trial) <= 12 else "test"
            assert e["split"] == want, clip
        else:
            sides[subject].add(e["split"])
    assert all(len(s) == 1 for s in sides.values()), {k: v for k, v in sides.items() if len(v) > 1}
    assert sides["60"] == sides["61"]                     # salsa partners, recorded together


def test_every_split_holds_walking_playground_and_dance(split):
    for name in cmu_data.SPLITS:
        types = {e["type"] for e in cmu_data.clips_of(split, name).values()}
        assert {"walk", "climb/playground", "dance"} <= types, (name, types)


def test_every_clip_names_its_file_hash_rate_and_type(split):
    assert len(split["clips"]) == 153 and "mocap.cs.cmu.edu" in split["attribution"]
    for clip, e in split["clips"].items():
        assert e["file"].startswith(clip.split("_")[0] + "/") and e["file"].endswith((".bvh.gz", ".amc.gz"))
        assert len(e["sha256"]) == 64 and e["type"] in cmu_data.TYPES and e["fps"] in (30.0, 60.0, 120.0)
        assert ("skeleton" in e) == e["file"].endswith(".amc.gz")
    assert split["clips"]["35_02"]["fps"] == 30.0 and split["clips"]["60_01"]["scale"] == cmu_data.SCALES["60"]


def test_a_changed_or_missing_file_is_named(tmp_path):
    (tmp_path / "07").mkdir()
    (tmp_path / "07" / "07_01.bvh.gz").write_bytes(b"not the clip")
    doc = {"clips": {"07_01": {"split": "train", "file": "07/07_01.bvh.gz", "sha256": "0" * 64},
                     "07_02": {"split": "train", "file": "07/07_02.bvh.gz", "sha256": "0" * 64}}}
    problems = cmu_data.check_files(tmp_path, doc)
    assert problems == [f"07_01: {tmp_path / '07' / '07_01.bvh.gz'} differs from the split's SHA-256",
                        f"07_02: {tmp_path / '07' / '07_02.bvh.gz'} is missing"]
    with pytest.raises(ValueError, match="do not match the split"):
        cmu_data.convert(tmp_path, tmp_path / "out", doc)
    assert not (tmp_path / "out").exists()


def test_the_index_table_is_read_row_by_row(tmp_path):
    (tmp_path / "INDEX.md").write_text(
        "# clips\n\n| subject | trial | description | type | format | frames | fps | seconds |\n"
        "| --- | --- | --- | --- | --- | ---: | ---: | ---: |\n"
        "| 35 | 02 | walk | walk | AMC | 103 | 30 | 3.4 |\n"
        "| 131 | 01 | Start Walk Stop | walk | BVH | 994 | 120 | 8.3 |\n")
    rows = cmu_data.read_index(tmp_path)
    assert [(r["subject"], r["trial"], r["format"], r["fps"]) for r in rows] == [
        ("35", "02", "amc", 30.0), ("131", "01", "bvh", 120.0)]


def test_the_files_match_their_hashes(cmu, split):
    assert cmu_data.check_files(cmu, split) == []


def test_converted_splits_keep_their_clips_apart_with_the_true_rate_size_and_type(cmu, split, tmp_path):
    doc = dict(split, clips={c: split["clips"][c] for c in ("01_11", "35_02", "60_01", "05_01")})
    frames = cmu_data.convert(cmu, tmp_path, doc, log=lambda *_: None)
    assert [p.stem for p in sorted((tmp_path / "train").glob("*.npz"))] == ["35_02", "60_01"]
    assert [s.name for s in load_split(tmp_path, "val")] == ["01_11"]
    assert [s.name for s in load_split(tmp_path, "test")] == ["05_01"]
    index = json.loads((tmp_path / "index.json").read_text())
    assert index["clips"] == {"train": ["35_02", "60_01"], "val": ["01_11"], "test": ["05_01"]}
    assert sum(frames.values()) == index["frames"]["train"] + index["frames"]["val"] + index["frames"]["test"]
    walk = load_sequence(tmp_path / "train" / "35_02.npz")    # 102 AMC frames at 30 fps: 3.4 s, not 0.85 s
    assert walk.frames == 102 and walk.behaviour_names[walk.behaviour[0]] == "walk"
    salsa = load_sequence(tmp_path / "train" / "60_01.npz")
    leg = np.linalg.norm(salsa.joints[:, SMPLX22.index("left_hip")] - salsa.joints[:, SMPLX22.index("left_ankle")],
                         axis=-1)
    assert 0.75 < np.median(leg) < 0.92                                 # an adult's leg, not 0.64 m
    assert salsa.behaviour_names[salsa.behaviour[0]] == "dance"


def test_the_table_counts_minutes_and_the_3_s_windows_each_clip_holds():
    table = cmu_data.split_table({"train": {"walk": [89, 90, 100]}, "val": {"dance": [1800]}, "test": {}})
    rows = {line.split(" | ")[0].strip("| "): line for line in table.splitlines()[2:]}
    assert rows["walk"] == "| walk | 0.15 | 3 | – | – | – | – |"              # 0 + 1 + 2 windows
    assert rows["dance"] == "| dance | – | – | 1.00 | 172 | – | – |"
    assert rows["all"] == "| all | 0.15 | 3 | 1.00 | 172 | – | – |" and rows["run"].count("–") == 6


def test_fitted_conversion_writes_k_scenes_per_training_clip_and_keeps_val_and_test_on_the_floor(cmu, split, tmp_path):
    doc = dict(split, clips={c: split["clips"][c] for c in ("35_02", "01_11")})
    logged = []
    cmu_data.convert(cmu, tmp_path, doc, log=logged.append, fitted=2)
    assert [p.stem for p in sorted((tmp_path / "train").glob("*.npz"))] == ["35_02_s0", "35_02_s1"]
    a, b = (load_sequence(tmp_path / "train" / f"35_02_s{k}.npz") for k in range(2))
    assert a.scene_id == b.scene_id == "35_02" and a.frames == b.frames == 102
    assert a.solid_boxes is not None and not np.array_equal(a.solid_boxes, b.solid_boxes)
    assert a.contact_joint_point.shape == (102, 22) and (a.contact_joint_point >= 0).any()
    assert np.all(a.contact_joint_point < len(a.scene_points))
    val = load_sequence(tmp_path / "val" / "01_11.npz")
    assert val.solid_boxes is None and np.all(val.scene_points[:, 2] == 0)
    index = json.loads((tmp_path / "index.json").read_text())
    assert index["fitted"]["scenes_per_clip"] == 2 and index["fitted"]["roles"]["walk"]["scenes"] == 2
    assert "fitted scenes" in logged[-1] and "| walk |" in logged[-1]
