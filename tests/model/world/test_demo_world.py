"""The demo's world (numpy): a room with stairs, a chair and a table, a walk toward the chair, and
the checks the demo applies to its forecast."""
import numpy as np
import pytest

from model.skeleton import SMPLX22
from model.world.demo_world import check_forecast, demo_world
from model.world.scenes import FURNITURE

FEET = [SMPLX22.index(n) for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")]


@pytest.fixture(scope="module")
def world():
    return demo_world(0)


def test_the_demo_world_is_the_same_for_a_seed_and_has_stairs_a_chair_and_a_table(world):
    again = demo_world(0)
    assert again.seed == world.seed and np.array_equal(again.joints, world.joints)
    assert world.scene.flights and "step" in world.kinds and "furniture" in world.kinds
    assert world.seat.backrest and world.seat.depth < 0.6
    f = world.forecast_frame
    assert f >= 45 and len(world.joints) >= f + 61
    assert np.linalg.norm(world.joints[f, 0, :2] - world.seat.front) == pytest.approx(2.5, abs=0.1)


def test_the_true_future_passes_the_demo_checks(world):
    f = world.forecast_frame
    future = world.joints[f + 1:f + 61]
    out = check_forecast(world, future[:, 0], future[:, FEET])
    assert out["ok"], out["problems"]
    assert out["distance_to_chair_m"][1] < out["distance_to_chair_m"][0] - 1.0


def test_standing_still_a_sunken_foot_and_a_root_in_furniture_each_fail(world):
    f = world.forecast_frame
    still = np.repeat(world.joints[f:f + 1], 60, 0)
    assert "does not head toward the chair" in check_forecast(world, still[:, 0], still[:, FEET])["problems"][0]

    future = world.joints[f + 1:f + 61].copy()
    future[20:30, FEET[0], 2] -= 0.2                    # the ankle well below the floor
    out = check_forecast(world, future[:, 0], future[:, FEET])
    assert not out["ok"] and out["deepest_foot_mm"] > 100

    box = world.boxes[world.scene.kind == FURNITURE][0]
    root = world.joints[f + 1:f + 61, 0].copy()
    root[10] = (box[:3] + box[3:]) / 2                  # through the middle of a piece of furniture
    out = check_forecast(world, root, world.joints[f + 1:f + 61][:, FEET])
    assert out["root_in_furniture_frames"] == 1 and not out["ok"]
