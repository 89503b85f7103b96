"""The pose gain (model/calibrate.py, forecaster.with_pose_gain): chosen on validation windows, stored in
the checkpoint, applied by the forecaster."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from model.baselines import ZeroVelocity
from model.calibrate import pose_gain_errors, pose_speed_errors, still_speed_errors, write_pose_gain
from model.checkpoint import CheckpointMeta, save_checkpoint
from model.data.sequence_io import MotionSequence
from model.data.windows import WindowDataset
from model.forecaster import Forecaster, with_pose_gain
from model.metrics import pose_error
from model.motion_net import MotionNet, MotionNetConfig
from model.skeleton import SMPLX22


def walking_sequence(frames):
    """A rigid body gliding along +x at 1 m/s over a floor grid (its pose never changes)."""
    g = np.random.default_rng(0)
    offsets = g.normal(0, 0.3, (22, 3))
    offsets[0] = 0
    t = np.arange(frames) / 30.0
    x = np.stack([t, np.zeros(frames), np.full(frames, 0.95)], -1)[:, None] + offsets[None]
    grid = np.arange(-1, 7, 0.05)
    floor = np.stack(np.meshgrid(grid, np.arange(-2, 2, 0.05)), -1).reshape(-1, 2)
    return MotionSequence(joints=x, scene_points=np.c_[floor, np.zeros(len(floor))], skeleton="smplx22",
                          fps=30.0, scene_id="s", name="walker")


@pytest.fixture(scope="module")
def motion(tmp_path_factory):
    torch.manual_seed(0)
    cfg = MotionNetConfig.lite()
    cfg.use_contact = False
    net = MotionNet(cfg).eval()
    torch.nn.init.normal_(net.out_mlp.weight, std=0.02)            # a network whose pose moves
    path = tmp_path_factory.mktemp("calibrate") / "motion.safetensors"
    save_checkpoint(path, net.state_dict(), CheckpointMeta(stage="motion", config=cfg.to_dict(), skeleton="smplx22",
                                                            num_points=256))
    return path


def test_a_gain_of_zero_holds_the_last_pose_and_one_keeps_the_forecast():
    g = np.random.default_rng(0)
    joints, last = g.normal(size=(2, 5, 22, 3)), g.normal(size=(2, 22, 3))
    held = with_pose_gain(joints, last, 0.0, 0)
    assert np.allclose(held[:, :, 0, :2], joints[:, :, 0, :2])                  # the path over the ground kept
    assert np.allclose(held[:, :, 0, 2], last[:, None, 0, 2])                   # the height held with the pose
    assert np.allclose(held - held[:, :, :1], (last - last[:, :1])[:, None])
    assert np.allclose(with_pose_gain(joints, last, 1.0, 0), joints)
    half = with_pose_gain(joints, last, 0.5, 0)
    assert np.allclose(half, (held + joints) / 2)


def test_the_gains_are_scored_on_windows_stored_in_the_checkpoint_and_used(motion):
    windows = WindowDataset([walking_sequence(frames=150)], num_points=256, stride=10)
    model = Forecaster.from_files(None, motion, device="cpu", keep_lengths=False, pose_gain=1.0, pose_speed=0,
                                  still_speed=0)
    table = pose_gain_errors(model, windows, gains=(0.0, 0.5, 1.0))
    # Gain 0 is zero velocity's pose: the last pose held.
    zv = ZeroVelocity(SMPLX22)
    items = [windows[k] for k in range(len(windows))]
    j = torch.stack([it["joints"] for it in items]).numpy()
    held = zv.forecast_batch(j[:, :30], np.zeros((len(items), 1, 3))).joints
    assert table[0.0] == pytest.approx(pose_error(held, j[:, 30:], 0).mean(), abs=1e-3)
    assert table[0.0] < 1e-3 < table[0.5] < table[1.0]          # a pose that never changes: the hold is best
    with pytest.raises(ValueError, match="without its own gain"):
        pose_gain_errors(Forecaster.from_files(None, motion, device="cpu"), windows)

    write_pose_gain(motion, 0.5, table, "walker:val")
    again = Forecaster.from_files(None, motion, device="cpu", pose_speed=0)
    assert again.pose_gain == 0.5 and again.meta.extra["pose_gain_table"]["0.5"] == pytest.approx(table[0.5])
    past = j[:1, :30]
    a = again.forecast_batch(past, np.zeros((1, 1, 3))).joints
    plain = Forecaster.from_files(None, motion, device="cpu", pose_gain=1.0, pose_speed=0)
    b = plain.forecast_batch(past, np.zeros((1, 1, 3))).joints
    assert not np.allclose(a, b, atol=1e-4) and np.allclose(a[:, :, 0, :2], b[:, :, 0, :2], atol=1e-5)


def test_the_still_speeds_are_scored_on_the_networks_own_path(motion):
    """A body standing (its walk slowed to nothing): damping puts its forecast root where it stands;
    the walker at 1 m/s is faster than every speed scored and keeps the network's path."""
    walker = walking_sequence(frames=150)
    standing = MotionSequence(joints=np.repeat(walker.joints[:1], 150, axis=0), scene_points=walker.scene_points,
                              skeleton="smplx22", fps=30.0, scene_id="s", name="standing")
    model = Forecaster.from_files(None, motion, device="cpu", keep_lengths=False, pose_gain=1.0, stand=False,
                                  still_speed=0.0, pose_speed=0.0)
    moving = still_speed_errors(model, WindowDataset([walker], num_points=256, stride=10), speeds=(0.0, 0.4, 0.8))
    assert moving[0.4] == moving[0.0] and moving[0.8] == moving[0.0]
    still = still_speed_errors(model, WindowDataset([standing], num_points=256, stride=10), speeds=(0.0, 0.4))
    assert still[0.4] < still[0.0]                                 # the root kept in place over the ground
    with pytest.raises(ValueError, match="without its own"):
        still_speed_errors(Forecaster.from_files(None, motion, device="cpu"), WindowDataset([walker], num_points=256))
    # The pose gain from the speed: a body standing keeps its pose (no pose error: it never changes),
    # the walker at 1 m/s, faster than the speed, gets the network's pose as a gain of 1 gives it.
    held = pose_speed_errors(model, WindowDataset([standing], num_points=256, stride=10), speeds=(0.0, 0.6))
    assert held[0.6] < 1e-3 < held[0.0]
    walked = pose_speed_errors(model, WindowDataset([walker], num_points=256, stride=10), speeds=(0.6,))
    gain_one = pose_gain_errors(model, WindowDataset([walker], num_points=256, stride=10), gains=(1.0,))
    assert walked[0.6] == pytest.approx(gain_one[1.0], abs=1e-6)
