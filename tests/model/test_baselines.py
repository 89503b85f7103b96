import numpy as np

from model.baselines import ConstantVelocity, DampedConstantVelocity, ZeroVelocity
from model.skeleton import SMPLX22


def _walking_past(v=(0.04, 0.0, 0.0)):
    """30 frames of a rigid body moving at v metres per frame."""
    rest = np.random.default_rng(0).normal(size=(22, 3)).astype(np.float32) * 0.3
    t = np.arange(30, dtype=np.float32)[:, None, None]
    return rest[None] + t * np.asarray(v, np.float32)


def test_zero_velocity_repeats_the_last_pose():
    past = _walking_past()
    out = ZeroVelocity(SMPLX22).forecast(past, np.zeros((0, 3), np.float32))
    assert out.joints.shape == (60, 22, 3)
    assert np.allclose(out.joints, past[-1])


def test_constant_velocity_continues_a_steady_walk_exactly():
    past = _walking_past()
    out = ConstantVelocity(SMPLX22).forecast(past, np.zeros((0, 3), np.float32))
    t = np.arange(1, 61, dtype=np.float32)[:, None, None]
    assert np.allclose(out.joints, past[-1] + t * np.array([0.04, 0, 0], np.float32), atol=1e-5)


def test_damped_velocity_starts_like_constant_velocity_and_travels_less():
    past = _walking_past()
    cv = ConstantVelocity(SMPLX22).forecast(past, np.zeros((0, 3), np.float32)).joints
    dv = DampedConstantVelocity(SMPLX22, tau=1.0).forecast(past, np.zeros((0, 3), np.float32)).joints
    step_cv, step_dv = cv[0, 0, 0] - past[-1, 0, 0], dv[0, 0, 0] - past[-1, 0, 0]
    assert abs(step_dv - step_cv) / step_cv < 0.02
    travelled = dv[-1, 0, 0] - past[-1, 0, 0]
    assert abs(travelled - 0.04 * 30 * (1 - np.exp(-2.0))) < 1e-4   # tau (1 - e^{-T/tau})


def test_baseline_contacts_come_from_the_predicted_joints():
    past = _walking_past(v=(0, 0, 0))
    pts = past[-1, [7]] + np.array([[0.0, 0.0, -0.05]], np.float32)    # a point under the left ankle
    out = ZeroVelocity(SMPLX22).forecast(past, pts)
    assert out.contact_maps.shape == (60, 22, 1)
    assert out.contact_points[0, 7, 3] == 1.0
    assert np.allclose(out.contact_points[0, 7, :3], pts[0])
