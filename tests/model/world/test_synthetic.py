"""Plausibility of the synthetic world (issue 3, §2-3): checked on generated motions."""
from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from model.data.sequence_io import MotionSequence
from model.skeleton import SMPLX22, bone_lengths
from model.world.character import sample_body
from model.world.locomotion import ankle_xy_of
from model.world.scenes import FLOOR, WALKABLE, points_in_boxes, surface_height
from model.world.story import FEATURES, features_for
from model.world.synthetic import (
    SyntheticConfig,
    generate_motion,
    generate_sequence,
    is_travel,
    split_of,
)
from model.world.timeline import TAGS
from model.world_stats import world_statistics

FEET = [SMPLX22.index(n) for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")]
CONFIG = SyntheticConfig()          # the default data set (seed 0)
COUNT = 60          # its first sequences: enough for the coverage statistics, ~17 s to make


@pytest.fixture(scope="module")
def motions():
    """(scene, body, motion) of the first COUNT sequences of the default data set: activities in
    buildings and, every third scene, travel through large spaces."""
    return [generate_motion(i, CONFIG)[:3] for i in range(COUNT)]


@pytest.fixture(scope="module")
def activities(motions):
    """The activity sequences among them (the behaviours the story features)."""
    return [m for i, m in enumerate(motions) if not is_travel(i // CONFIG.per_scene, CONFIG)]


def test_stance_feet_move_at_most_1_mm_per_frame(motions):
    stance_frames = 0
    for _, _, m in motions:
        held = m.contact[1:, FEET] & m.contact[:-1, FEET]
        step = np.linalg.norm(np.diff(m.joints[:, FEET], axis=0), axis=-1)
        assert step[held].max(initial=0.0) <= 1e-3
        stance_frames += held.any(1).sum()
    # ...and feet really are labelled planted most of the time (the test is not vacuous).
    assert stance_frames > 0.8 * sum(len(m.joints) for _, _, m in motions)


def test_ankles_and_feet_stay_above_the_floor_or_tread_under_them(motions):
    for scene, _, m in motions:
        walkable = scene.boxes[np.isin(scene.kind, WALKABLE)]
        for names, least in ((("left_ankle", "right_ankle"), 0.04), (("left_foot", "right_foot"), 0.01)):
            for name in names:
                p = m.joints[:, SMPLX22.index(name)]
                above = p[:, 2] - surface_height(walkable, p[:, :2], p[:, 2])
                assert above.min() >= least, (scene.scene_id, name, above.min())


def test_every_foothold_rests_on_one_surface_under_ankle_and_foot(motions):
    """Feet stand on floors, treads and box tops, not across a stair nosing or a box edge."""
    for scene, body, m in motions:
        for side in range(2):
            for p in m.plants[side]:
                ankle = ankle_xy_of(body, p)
                h = scene.surface_height(np.stack([ankle, p.toe[:2]]), np.full(2, p.ground + 0.02))
                assert np.allclose(h, p.ground, atol=1e-6), (scene.scene_id, p)


def test_no_joint_is_inside_furniture_walls_or_steps_unless_touching_there(motions):
    for scene, _, m in motions:
        solids = scene.boxes[scene.kind != FLOOR]
        inside = points_in_boxes(m.joints.reshape(-1, 3), solids).reshape(m.joints.shape[:2])
        assert not (inside & ~m.contact).any(), scene.scene_id
        # A joint at its contact rests on the surface, it does not sink in.
        assert not inside.any()


def test_bone_lengths_vary_by_less_than_1_mm(motions):
    for _, _, m in motions:
        lengths = bone_lengths(m.joints, SMPLX22)
        assert np.ptp(lengths, axis=0).max() < 1e-3


def test_joint_speeds_stay_under_6_m_per_s_walking_and_3_times_the_body_running(motions):
    for _, _, m in motions:
        pelvis = np.linalg.norm(np.diff(m.joints[:, 0, :2], axis=0), axis=-1).max() * 30
        assert np.linalg.norm(np.diff(m.joints, axis=0), axis=-1).max() * 30 < max(6.0, 3.0 * pelvis)


def test_99th_percentile_of_joint_acceleration_is_under_50_m_per_s2(motions):
    acc = np.concatenate([np.linalg.norm(m.joints[2:] - 2 * m.joints[1:-1] + m.joints[:-2], axis=-1).ravel()
                          for _, _, m in motions]) * 30 ** 2
    assert np.percentile(acc, 99) < 50.0


def test_every_behaviour_covers_15_percent_of_the_90_frame_windows_of_the_activities(activities):
    covered = np.zeros(len(TAGS))
    windows = 0
    for _, _, m in activities:
        for s in range(0, len(m.tag) - 90 + 1, 5):
            covered += np.bincount(m.tag[s:s + 90], minlength=len(TAGS)) >= 10   # 1/3 s of it
            windows += 1
    share = dict(zip(TAGS, covered / windows))
    assert min(share.values()) >= 0.15, share


def test_walking_speeds_between_activities_span_slow_to_brisk(activities):
    walk = TAGS.index("walk")
    top = []
    for _, _, m in activities:
        v = np.linalg.norm(np.diff(m.joints[:, 0, :2], axis=0), axis=1) * 30
        on = m.tag[1:] == walk
        if on.any():
            top.append(v[on].max())
    assert min(top) < 0.9 and max(top) > 1.5 and max(top) < 1.95


def test_bodies_vary_in_stature_and_proportions():
    rng = np.random.default_rng(0)
    bodies = [sample_body(rng) for _ in range(300)]
    heights = np.array([b.height for b in bodies])
    assert heights.min() >= 1.5 and heights.max() <= 1.95 and np.ptp(heights) > 0.4
    legs = np.array([b.leg_length.mean() / b.height for b in bodies])
    arms = np.array([b.arm_length.mean() / b.height for b in bodies])
    assert np.ptp(legs) > 0.04 and np.ptp(arms) > 0.04


def test_contact_labels_point_at_scene_points_close_to_the_joint():
    seq = generate_sequence(1, CONFIG)
    c = seq.contact_joint_point
    f, j = np.nonzero(c >= 0)
    assert len(f) > seq.frames                   # feet, at least, touch the ground
    d = np.linalg.norm(seq.joints[f, j] - seq.scene_points[c[f, j]], axis=-1)
    # Within the paper's 0.3 m contact distance (an ankle sits 6-11 cm over its floor point).
    assert d.max() < 0.3
    feet = np.isin(j, FEET)
    assert np.abs(seq.scene_points[c[f, j]][feet, 2] - seq.joints[f[feet], j[feet], 2]).max() < 0.12


def test_both_splits_feature_every_behaviour_equally():
    # The test split takes every 10th scene: it must not see only some of the behaviours.
    config = SyntheticConfig()
    for split in ("train", "test"):
        counts = Counter(f for i in range(config.sequences) if split_of(i // config.per_scene, config) == split
                         and not is_travel(i // config.per_scene, config) for f in features_for(i))
        assert set(counts) == set(FEATURES) and max(counts.values()) == min(counts.values()), counts


def test_windows_moving_faster_than_0_8_m_per_s_mostly_keep_going_as_people_do(motions):
    # The habit the activity story alone taught: every walk ends at a target a few metres away
    # (median next-2-s speed 0.73 x the current one, 17.5 % of windows below 0.4 x, where real walks
    # keep 0.90 and under 5 %). With the travel scenes the default set keeps going.
    seqs = [MotionSequence(joints=m.joints, scene_points=np.zeros((1, 3)), skeleton="smplx22", fps=30.0,
                           scene_id=scene.scene_id, name=scene.scene_id) for scene, _, m in motions]
    stats = world_statistics(seqs)
    assert stats["speed_ratio_windows"] > 500
    assert stats["speed_ratio_median"] >= 0.8 and stats["speed_ratio_below_0_4"] <= 0.15, stats
