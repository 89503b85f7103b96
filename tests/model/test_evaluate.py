"""The evaluation: the paper's tables, contact quality, plausibility, and the files it writes."""
import json

import numpy as np
import pytest
import torch

from blender_scenes import write_checkpoints
from model import evaluate
from model.checkpoint import CheckpointMeta, save_checkpoint
from model.motion_net import MotionNet, MotionNetConfig
from model.skeleton import SMPLX22
from model.world.synthetic import SyntheticConfig, generate_dataset


def _floor(n=400, size=2.0, z=0.0):
    g = np.random.default_rng(0)
    xy = g.uniform(-size, size, (n, 2))
    return np.concatenate([xy, np.full((n, 1), z)], 1).astype(np.float32)


def _standing(frames=60):
    j = np.zeros((frames, 22, 3), np.float32)
    j[:, :, 2] = np.linspace(0.0, 1.6, 22)          # every joint above the floor...
    for name in ("left_ankle", "right_ankle", "left_foot", "right_foot"):
        j[:, SMPLX22.index(name), 2] = 0.0           # ...but the feet, which stand on it
    return j


def test_a_foot_sliding_on_the_floor_slides_by_its_step_and_a_sunken_one_is_that_deep():
    floor = _floor(4000)
    j = _standing()
    still = evaluate.plausibility(j, floor, SMPLX22, 30.0)
    assert np.max(still["slide_mm_per_frame"]) == pytest.approx(0.0, abs=1e-6)
    assert np.max(still["depth_mm"]) == pytest.approx(0.0, abs=1e-6)
    j[:, SMPLX22.index("left_ankle"), 0] = np.arange(60) * 0.01     # 1 cm per frame
    j[:, SMPLX22.index("right_ankle"), 2] = -0.025                  # 2.5 cm into the floor
    out = evaluate.plausibility(j, floor, SMPLX22, 30.0)
    assert np.max(out["slide_mm_per_frame"]) == pytest.approx(10.0, abs=1e-3)
    assert np.max(out["depth_mm"]) == pytest.approx(25.0, abs=1e-3)


def test_sliding_is_also_measured_on_the_true_stance_frames_and_a_deep_frame_is_one_below_1cm():
    floor = _floor(4000)
    truth = _standing()
    j = _standing()
    j[:, SMPLX22.index("left_ankle"), 0] = np.arange(60) * 0.01     # the forecast foot slides 1 cm per frame
    j[:30, SMPLX22.index("right_foot"), 2] = -0.015                 # 1.5 cm deep for half the frames
    out = evaluate.plausibility(j, floor, SMPLX22, 30.0, truth)
    assert np.max(out["true_stance_slide_mm_per_frame"]) == pytest.approx(10.0, abs=1e-3)
    assert (out["deep_frames"], out["frames"]) == (30, 60)
    truth[:, SMPLX22.index("left_ankle"), 0] = np.arange(60) * 0.02   # the true foot moves: not a stance
    moving = evaluate.plausibility(j, floor, SMPLX22, 30.0, truth)
    assert max(moving["true_stance_slide_mm_per_frame"]) == pytest.approx(0.0, abs=1e-6)
    summary = evaluate.summarise_plausibility([out])
    assert summary["frames_deeper_than_1cm_pct"] == pytest.approx(50.0)


def _result(real, model, zv, cv, wo, slide=1.0, deep=0.5):
    cols = ("0.5s", "1.0s", "1.5s", "2.0s", "mean")

    def row(path, pose):
        return {"path": dict(zip(cols, path)), "pose": dict(zip(cols, pose))}

    return {"real": real, "overall": {"model": row(*model), "zero_velocity": row(*zv), "constant_velocity": row(*cv),
                                      "model_without_contacts": row(*wo), "model_gt_contacts": row(*model)},
            "plausibility": {"model": {"true_stance_slide_mm_per_frame_mean": slide,
                                       "frames_deeper_than_1cm_pct": deep}}, "contact_quality": {}}


def test_a_real_split_is_judged_against_the_better_baseline_at_each_horizon():
    from model.evaluation_report import acceptance

    zv = ((100, 200, 300, 400, 250), (50, 100, 150, 200, 125))
    cv = ((80, 300, 500, 700, 400), (60, 120, 180, 240, 150))
    good = ((70, 170, 250, 350, 210), (45, 90, 130, 170, 110))
    holds = dict((c, ok) for c, ok, _ in acceptance(_result(True, good, zv, cv, wo=((0,) * 5, (0,) * 5))))
    assert holds["path error at 1.0s <= 0.9 x the better baseline"]          # 170 <= 0.9 x min(200, 300)
    assert holds["path error at 2.0s <= 0.9 x the better baseline"]          # 350 <= 0.9 x 400
    assert holds["pose error <= zero velocity's at 0.5, 1, 1.5 and 2 s"]
    assert holds["mean pose error <= 0.9 x zero velocity"]                  # 110 <= 112.5
    assert not holds["predicted contacts beat w/o contact on mean path by >= 5 %"]
    one_worse = (good[0], (45, 101, 130, 170, 110))
    holds = dict((c, ok) for c, ok, _ in acceptance(_result(True, one_worse, zv, cv, wo=zv, slide=2.5)))
    assert not holds["pose error <= zero velocity's at 0.5, 1, 1.5 and 2 s"]
    assert not holds["foot slide on true stance frames <= 2 mm/frame"]
    assert holds["predicted contacts beat w/o contact on mean path by >= 5 %"]   # 210 <= 0.95 x 250


def test_contact_quality_counts_flags_and_measures_point_error_by_hand():
    maps = np.zeros((1, 2, 22, 3), np.float32)
    maps[0, 0, 7, 1] = 0.9        # joint 7 flagged at frame 0 (true), at frame 1 not (a miss)
    maps[0, 1, 8, 2] = 0.9        # joint 8 flagged at frame 1 (false alarm)
    points = np.zeros((1, 2, 22, 4), np.float32)
    points[0, 0, 7] = [1.0, 0.0, 0.0, 1.0]
    labels = np.zeros((1, 2, 22), bool)
    labels[0, :, 7] = True
    xyz = np.zeros((1, 2, 22, 3), np.float32)
    xyz[0, 0, 7] = [1.0, 0.03, 0.04]                                   # 5 cm from the predicted point
    true_maps = np.zeros_like(maps)
    true_maps[0, 1, 8, 0] = 0.5   # by the true maps, only joint 8 at frame 1 is within the distance
    q = evaluate.contact_quality(maps, points, true_maps, labels, xyz, eps=0.32)
    assert (q["tp"], q["fp"], q["fn"]) == (1, 1, 1)
    assert (q["map_tp"], q["map_fp"], q["map_fn"]) == (1, 1, 0)
    assert q["point_err_mm"] == pytest.approx([50.0])
    assert q["mse_sum"] == pytest.approx(2 * 0.81 + 0.5 ** 2) and q["mse_count"] == maps.size


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    root = tmp_path_factory.mktemp("eval")
    generate_dataset(root / "data", SyntheticConfig(sequences=2, test_every=1, min_seconds=6, max_seconds=6),
                     workers=1, progress=False)
    folder = root / "weights"
    folder.mkdir()
    contact, motion = write_checkpoints(folder, num_points=128)
    contact.rename(folder / "contact_lite.safetensors")
    motion.rename(folder / "motion_lite.safetensors")
    torch.manual_seed(1)
    ablation = MotionNet(MotionNetConfig(use_contact=False))
    save_checkpoint(folder / "motion_nocontact_lite.safetensors", ablation.state_dict(),
                    CheckpointMeta(stage="motion", config=ablation.config.to_dict(), skeleton="smplx22",
                                   num_points=128))
    return root


def test_evaluate_writes_every_table_for_every_method(weights, tmp_path, capsys):
    evaluate.main(["--data", str(weights / "data"), "--weights", str(weights / "weights"),
                   "--out", str(tmp_path), "--max-windows", "6", "--threads", "1", "--no-progress"])
    res = json.loads((tmp_path / "evaluation.json").read_text())["sets"]["data test"]
    methods = {"model", "model_gt_contacts", "model_without_contacts", "zero_velocity",
               "constant_velocity", "damped_constant_velocity"}
    assert set(res["overall"]) == methods and res["windows"] == 6
    for r in res["overall"].values():
        assert set(r["path"]) == set(r["pose"]) == {"0.5s", "1.0s", "1.5s", "2.0s", "mean"}
        assert all(np.isfinite(v) and v >= 0 for v in list(r["path"].values()) + list(r["pose"].values()))
        for kind in ("path", "pose"):      # every mean has its interval over the set's clips, around it
            assert set(r[f"{kind}_ci"]) == set(r[kind])
            for c, (lo, hi) in r[f"{kind}_ci"].items():
                assert (res["clips"] == 1 and np.isnan(lo) and np.isnan(hi)) or lo - 1e-6 <= r[kind][c] <= hi + 1e-6
    assert set(res["contact_quality"]) == {"stage1", "repeat_last_map"}
    assert set(res["plausibility"]) == methods
    assert res["per_behaviour"] and all(set(v) - {"windows", "clips"} == methods for v in res["per_behaviour"].values())
    md = (tmp_path / "evaluation.md").read_text()
    assert "| zero_velocity |" in md and "Contact quality" in md and "plausibility" in md
    assert md in capsys.readouterr().out
    png = (tmp_path / "error_vs_horizon.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000


def test_other_checkpoints_the_networks_own_lengths_and_no_mirror_are_scored_beside_the_shipped_ones(weights,
                                                                                                     tmp_path):
    run = tmp_path / "run_b"
    run.mkdir()
    (run / "motion_nocontact.safetensors").write_bytes(
        (weights / "weights" / "motion_nocontact_lite.safetensors").read_bytes())
    evaluate.main(["--data", str(weights / "data"), "--weights", str(weights / "weights"), "--out", str(tmp_path),
                   "--max-windows", "4", "--threads", "1", "--no-progress", "--network-lengths",
                   "--without-mirror", "--motion", str(run / "motion_nocontact.safetensors")])
    res = json.loads((tmp_path / "evaluation.json").read_text())["sets"]["data test"]["overall"]
    assert {"run_b", "model_network_lengths", "model_without_mirror"} <= set(res)
    assert res["model_without_mirror"]["path"] != res["model"]["path"]
    # The same weights as the shipped ablation: the same forecast.
    assert res["run_b"]["path"] == res["model_without_contacts"]["path"]
    assert res["run_b"]["pose"] == res["model_without_contacts"]["pose"]
    assert res["model_network_lengths"]["path"] == pytest.approx(res["model"]["path"], rel=1e-9)  # the pose only
