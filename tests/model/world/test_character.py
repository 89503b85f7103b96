"""The synthetic bodies vary as captured skeletons do: proportions measured by model.world_stats, the same
way as on the real clips, whose figures are committed beside this test (real_body_spread.json, with the
command that produced them)."""
import json
from pathlib import Path

import numpy as np
import pytest

from model.data.sequence_io import MotionSequence
from model.skeleton import SMPLX22
from model.world.character import (
    COLLAR,
    HIP,
    NECK,
    SHOULDER,
    SPINE1,
    SPINE2,
    SPINE3,
    sample_body,
    sample_captured_body,
    template_body,
)
from model.world_stats import PROPORTIONS, world_statistics

REAL = json.loads((Path(__file__).parent / "real_body_spread.json").read_text())
# Human bounds: the real min/max widened by 10 % of the value. The 11 real skeletons come from one studio:
# for a normal population an 11-body range spans about 3.2 std, and its 99 % interval reaches about a third
# of that range further on each side (7-10 % here); and other rigs place joints outside CMU's range (the
# SMPL-X template's hips are 3 % narrower than CMU's narrowest).
MARGIN = 0.10


def bounds(key: str) -> tuple[float, float]:
    return REAL[key]["min"] * (1 - MARGIN), REAL[key]["max"] * (1 + MARGIN)


def standing(bodies) -> dict:
    """world_stats' statistics of these bodies, each standing in its rest pose for a few frames."""
    return world_statistics([MotionSequence(joints=np.repeat(b.rest_joints()[None], 3, 0).astype(np.float32),
                                            scene_points=np.zeros((1, 3), np.float32), skeleton="smplx22",
                                            fps=30.0, scene_id="rest") for b in bodies])


@pytest.fixture(scope="module")
def bodies():
    rng = np.random.default_rng(0)
    return [sample_captured_body(rng) for _ in range(200)]


@pytest.fixture(scope="module")
def measured(bodies):
    stats = standing(bodies)
    assert stats["bodies"] == len(bodies)
    return stats


def test_hip_width_and_arm_length_spread_over_30_percent_around_the_template_and_cover_the_real_range(measured):
    template = standing([template_body()])
    for key in ("hip_width_over_leg", "arm_over_height"):
        v = measured[key]
        assert v["spread_pct"] >= 30, key
        assert v["min"] < template[key]["median"] < v["max"], key
        assert v["min"] <= REAL[key]["min"] and v["max"] >= REAL[key]["max"], key


def test_pelvis_height_against_leg_length_spreads_at_least_as_the_real_skeletons_do(measured):
    assert measured["pelvis_height_over_leg"]["spread_pct"] >= REAL["pelvis_height_over_leg"]["spread_pct"]


@pytest.mark.parametrize("key", PROPORTIONS)
def test_every_proportion_stays_within_the_human_bounds(measured, key):
    lo, hi = bounds(key)
    assert lo <= measured[key]["min"] and measured[key]["max"] <= hi, measured[key]


def test_hip_width_over_leg_length_never_leaves_the_human_range():
    rng = np.random.default_rng(1)
    ratio = np.array([b.hip_width / b.leg_length.mean() for b in (sample_captured_body(rng) for _ in range(2000))])
    lo, hi = bounds("hip_width_over_leg")
    assert lo <= ratio.min() and ratio.max() <= hi


def test_the_worlds_present_bodies_fail_the_hip_check():
    # The check can fail: `sample_body`'s independent 2-3 cm jitter puts hips 6-21 cm apart.
    rng = np.random.default_rng(1)
    ratio = np.array([b.hip_width / b.leg_length.mean() for b in (sample_body(rng) for _ in range(300))])
    lo, hi = bounds("hip_width_over_leg")
    assert ratio.min() < lo


def test_bone_lengths_spread_across_bodies_like_the_real_skeletons(measured):
    median, top = REAL["bone_length_cv_pct_median"], REAL["bone_length_cv_pct_max"]
    assert 0.7 * median <= measured["bone_length_cv_pct_median"] <= 1.5 * median
    assert measured["bone_length_cv_pct_max"] <= 1.5 * top


def test_broad_hips_go_with_broad_shoulders(bodies):
    hips = np.array([b.hip_width / b.leg_length.mean() for b in bodies])
    shoulders = np.array([np.ptp(b.rest_joints()[SHOULDER, 1]) / b.height for b in bodies])
    assert np.corrcoef(hips, shoulders)[0, 1] > 0.3


def test_bodies_are_mirrored_left_right_as_rigs_are(bodies):
    for b in bodies:
        left, right = (b.offsets[list(side)] for side in zip(*SMPLX22.left_right_pairs))
        gap = np.linalg.norm(left * (1, -1, 1) - right, axis=1)
        assert (gap <= 0.05 * np.linalg.norm(left, axis=1) + 1e-3).all()
        assert np.allclose(b.thigh[0], b.thigh[1], rtol=0.05) and np.allclose(b.upper_arm[0], b.upper_arm[1], rtol=0.05)


def test_statures_stay_in_range_and_the_spine_collars_and_shoulders_stay_in_order(bodies):
    heights = np.array([b.height for b in bodies])
    assert heights.min() >= 1.5 and heights.max() <= 1.95 and np.ptp(heights) > 0.4
    for b in bodies:
        x = b.rest_joints()
        assert (np.diff(x[[0, SPINE1, SPINE2, SPINE3, NECK], 2]) > 0.01).all()     # the spine rises
        assert (x[COLLAR, 2] < x[NECK, 2]).all() and (x[SHOULDER, 2] < x[NECK, 2]).all()
        assert (np.abs(x[SHOULDER, 1]) > np.abs(x[COLLAR, 1])).all()
        assert (x[HIP, 2] > x[SMPLX22.index("left_knee"), 2] + 0.3).all()
