"""The scene beneath the feet (model/ground.py): the surface under a path, and a forecast stood on the scene."""
import numpy as np

from model.forecaster import Forecaster
from model.ground import FOOT_JOINTS, ground_lift, stand_on_scene, surface_beneath
from model.skeleton import SMPLX22
from model.world.demo_world import demo_world

FEET = [SMPLX22.index(j) for j in FOOT_JOINTS]


def test_the_surface_beneath_a_long_path_is_the_one_every_point_gives():
    rng = np.random.default_rng(3)
    path = np.cumsum(rng.normal(0, 0.05, size=(400, 3)), axis=0) + (0, 0, 0.3)     # 400 frames wandering
    points = rng.uniform(-6, 6, size=(800, 3)) * (1, 1, 0.1)
    r, reach = 0.2, 0.35
    d2 = ((path[:, None, :2] - points[None, :, :2]) ** 2).sum(-1)
    ok = (d2 <= r * r) & (points[None, :, 2] <= path[:, 2:3] + reach)
    dense = np.where(ok, points[None, :, 2], -np.inf).max(axis=1)
    dense = np.where(np.isfinite(dense), dense, np.nan)
    np.testing.assert_array_equal(surface_beneath(path, points, r, reach), dense)
    assert np.isfinite(dense).sum() > 100 and np.isnan(dense).sum() > 0


def _floor(height: float, size: float = 2.0, step: float = 0.02) -> np.ndarray:
    xs = np.arange(-size, size, step)
    x, y = np.meshgrid(xs, xs)
    return np.stack([x.ravel(), y.ravel(), np.full(x.size, height)], axis=1)


def _sinking_walk(frames: int = 60) -> np.ndarray:
    """A body walking along +x with its feet on the floor (z = 0) for 30 frames, then sinking to 8 cm
    below it."""
    rng = np.random.default_rng(0)
    body = rng.normal(0, 0.2, size=(SMPLX22.num_joints, 3)) + (0, 0, 1.0)
    body[FEET, 2] = [0.08, 0.08, 0.0, 0.0]                     # ankles above the toes, toes on the floor
    t = np.arange(frames)[:, None, None]
    sink = np.clip((t - 30) / (frames - 31), 0, 1) * np.array([0, 0, 0.08])
    return body[None] + t * np.array([0.03, 0.0, 0.0]) - sink


def test_a_forecast_below_the_floor_is_stood_on_it_and_keeps_its_pose_and_path_over_the_ground():
    joints = _sinking_walk()
    stood = stand_on_scene(joints[None], _floor(0.0)[None], FEET)[0]
    assert stood[:, FEET, 2].min() > -1e-9                      # no foot joint below the floor
    lift = stood[:, :, 2] - joints[:, :, 2]
    assert np.allclose(lift, lift[:, :1]) and (lift >= 0).all()  # the whole body moves, upward only
    assert np.array_equal(stood[..., :2], joints[..., :2])       # the path over the ground is its own
    assert np.abs(stood[:, FEET, 2].min(axis=1)).max() < 0.01   # raised onto the floor, not above it
    assert (lift[:26] == 0).all() and (lift[40:] > 0.01).all()  # raised where it sank, eased in


def test_a_surface_overhead_or_no_points_at_all_raise_nothing():
    joints = _sinking_walk()
    table = _floor(0.5)                                          # a table top 50 cm over the feet
    assert np.array_equal(stand_on_scene(joints[None], table[None], FEET)[0], joints)
    assert np.array_equal(stand_on_scene(joints[None], np.zeros((1, 0, 3)), FEET)[0], joints)
    assert np.array_equal(ground_lift(joints[:, FEET], _floor(-0.2), 0.05, 0.3), np.zeros(len(joints)))


def test_the_shipped_forecast_stands_on_a_floor_the_past_sank_into():
    """The demo's walk 10 cm lower, its foot joints 7 cm into the floor (a capture on a floor set too
    high): the raw forecast keeps them there, the forecast the user gets has them on it."""
    world = demo_world(0)
    f = world.forecast_frame
    past = world.joints[f - 29:f + 1] - (0, 0, 0.10)
    rng = np.random.default_rng(1)
    floor = _floor(0.0, size=2.5) + past[-1, 0] * (1, 1, 0)
    points = floor[rng.choice(len(floor), 2048, replace=False)]
    raw = Forecaster.from_files(stand=False).forecast(past, points).joints
    stood = Forecaster.from_files().forecast(past, points).joints
    under = surface_beneath(raw[:, FEET].reshape(-1, 3), points, 0.05, 0.3).reshape(-1, len(FEET))
    assert (np.nan_to_num(under - raw[:, FEET, 2]) > 0.01).any(axis=1).mean() > 0.1   # raw: often deep
    under = surface_beneath(stood[:, FEET].reshape(-1, 3), points, 0.05, 0.3).reshape(-1, len(FEET))
    assert (np.nan_to_num(under - stood[:, FEET, 2]) > 0.01).sum() == 0
    root = SMPLX22.root
    assert np.allclose(stood - stood[:, root:root + 1], raw - raw[:, root:root + 1], atol=1e-6)


def test_feet_sunk_past_the_reach_find_the_floor_the_body_last_stood_on():
    joints = _sinking_walk()
    joints[40:, :, 2] -= 0.4                                     # 40 cm more: the floor is out of reach above
    floor = _floor(0.0)[None]
    assert stand_on_scene(joints[None], floor, FEET)[0][50:, FEET, 2].max() < -0.3     # not found
    stood = stand_on_scene(joints[None], floor, FEET, floors=np.array([0.0]))[0]      # the feet were on z = 0
    assert stood[:, FEET, 2].min() > -1e-9
    table = _floor(0.5)[None]                                    # a table top above the floor stood on: not it
    assert np.array_equal(stand_on_scene(joints[None], table, FEET, floors=np.array([0.0]))[0], joints)
