"""Extended forecasts (model/extend.py): blocks chained past to past, seams joined without a jump."""
import numpy as np
import pytest
import torch

from model.checkpoint import CheckpointMeta
from model.contact_net import ContactNet, ContactNetConfig
from model.data.sequence_io import MotionSequence
from model.extend import blocks_for, extend_forecast, extend_steps, seam_blend
from model.extend_eval import growth
from model.forecaster import Forecaster
from model.motion_net import MotionNet, MotionNetConfig

N = 256


@pytest.fixture(scope="module")
def forecaster():
    torch.manual_seed(0)
    contact, motion = ContactNet(ContactNetConfig.lite()).eval(), MotionNet(MotionNetConfig.lite()).eval()
    meta = CheckpointMeta(stage="motion", config=motion.config.to_dict(), skeleton="smplx22", num_points=N)
    return Forecaster(contact, motion, meta, device="cpu")


def walking_past(frames=30, speed=0.04):
    g = np.random.default_rng(0)
    rest = g.normal(size=(22, 3)) * 0.3 + np.array([0, 0, 1.0])
    return rest[None] + np.arange(frames)[:, None, None] * np.array([speed, 0, 0])


def floor_near(roots):
    g = np.random.default_rng(1)
    pts = g.uniform(-2, 2, size=(len(roots), N, 3)) + roots[:, None]
    pts[..., 2] = 0.0
    return pts


def test_a_seam_continues_the_last_velocity_and_fades_back_to_the_block():
    before = np.zeros((1, 2, 1, 3))
    before[0, 1, 0] = (0.1, 0, 0)                       # moving 0.1 a frame
    block = np.full((1, 20, 1, 3), 5.0)                 # a block that starts far away
    out = seam_blend(before, block, frames=10)
    np.testing.assert_allclose(out[0, 0, 0], (0.2, 0, 0), atol=1e-12)
    np.testing.assert_allclose(out[0, 10:], block[0, 10:])
    assert np.all(np.diff(np.abs(out[0, :11, 0, 0] - 5.0)) <= 1e-12)   # the offset only shrinks


def test_six_seconds_are_three_blocks_without_a_jump_at_the_seams(forecaster):
    past = walking_past()[None]
    roots = []

    def near(r):
        roots.append(r.copy())
        return floor_near(r)

    steps = extend_steps(forecaster, past, near, 180)
    assert [next(steps), next(steps)] == [(1, 3), (2, 3)]
    with pytest.raises(StopIteration) as done:
        next(steps)
    out = done.value.value
    assert out.joints.shape == (1, 180, 22, 3) and out.contact_points.shape == (1, 180, 22, 4)
    assert len(out.blocks) == 3 and len(out.seconds) == 3 and blocks_for(180, 60) == 3
    np.testing.assert_allclose(roots[1][0], out.joints[0, 59, 0])          # block 2 sampled where block 1 ended
    speed = np.linalg.norm(np.diff(np.concatenate([past[0], out.joints[0]]), axis=0), axis=-1)   # [F, J]
    for seam in (30 + 60, 30 + 120):                    # the step into a block's first frame
        around = np.concatenate([speed[seam - 5:seam - 1], speed[seam + 1:seam + 5]])
        assert np.all(speed[seam] <= around.max(0) * 1.2 + 1e-3), seam


def test_the_first_block_is_the_plain_forecast_and_lengths_are_checked(forecaster):
    past = walking_past()
    plain = forecaster.forecast_batch(past[None], floor_near(past[None, -1, 0]))
    long = extend_forecast(forecaster, past[None], floor_near, 75)
    np.testing.assert_allclose(long.joints[0, :60], plain.joints[0], atol=1e-6)
    assert long.joints.shape[1] == 75
    with pytest.raises(ValueError, match="20 s"):
        extend_forecast(forecaster, past[None], floor_near, 601)


def test_the_growth_table_scores_every_long_enough_window(forecaster):
    joints = np.concatenate([walking_past(300)]).astype(np.float32)
    g = np.random.default_rng(2)
    scene = g.uniform(-3, 15, size=(4000, 3)).astype(np.float32)
    scene[:, 2] = 0
    seq = MotionSequence(name="walk", joints=joints, scene_points=scene, fps=30.0, skeleton="smplx22",
                         scene_id="floor")
    r = growth(forecaster, [seq], 180, stride=30)
    assert r["windows"] == len(range(0, 300 - 30 - 180 + 1, 30)) and r["clips"] == 1
    assert len(r["per_block"]["model"]["path"]) == 3 and len(r["per_frame"]["zero_velocity"]["pose"]) == 180
    assert r["per_block"]["constant_velocity"]["path"][0] < 1.0          # a straight walk: kept exactly
