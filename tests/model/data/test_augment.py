"""Body augmentation (model/data/augment.py): mirrored, scaled, re-proportioned and time-scaled bodies
keep what makes them bodies (legs, feet on the floor, contacts at their joints)."""
from __future__ import annotations

import numpy as np
import pytest

from model.data.augment import Augment, BodyChange, is_locomotion, time_scaled
from model.data.motion_windows import MotionWindows
from model.data.windows import WindowDataset
from model.skeleton import SMPLX22, bone_lengths, mirror_joints

J = SMPLX22.index
LEGS = [k for k, (_, c) in enumerate(SMPLX22.bones) if any(s in SMPLX22.joints[c] for s in ("knee", "ankle", "foot"))]


def body(frames=20, seed=0):
    """[F, 22, 3] a template-like body: the SMPL-X tree with fixed offsets, swaying, feet at z = 0."""
    g = np.random.default_rng(seed)
    off = np.zeros((22, 3))
    for j, p in enumerate(SMPLX22.parents):
        if p >= 0:
            off[j] = g.normal(0, 0.08, 3) + (0, 0.1 if "left" in SMPLX22.joints[j] else -0.1 if "right" in
                                             SMPLX22.joints[j] else 0, 0.1)
    x = np.zeros((frames, 22, 3))
    for j, p in enumerate(SMPLX22.parents):
        x[:, j] = (x[:, p] if p >= 0 else 0) + off[j] + (0.02 * np.sin(np.arange(frames) / 3))[:, None]
    x[..., 2] -= x[:, [J("left_foot"), J("right_foot")], 2].min(-1, keepdims=True)
    return x


def test_mirroring_swaps_left_and_right_and_twice_is_the_body_again():
    x = body()
    m = mirror_joints(x, SMPLX22)
    assert np.allclose(m[:, J("left_wrist")], x[:, J("right_wrist")] * (1, -1, 1))
    assert np.allclose(np.sort(bone_lengths(m, SMPLX22)), np.sort(bone_lengths(x, SMPLX22)))     # swapped sides
    assert np.allclose(mirror_joints(m, SMPLX22), x)


@pytest.mark.parametrize("seed", range(4))
def test_a_drawn_change_keeps_the_legs_and_the_feet_on_the_floor(seed):
    x = body(seed=seed)
    change = Augment(mirror=0.0, scale=(1.0, 1.0)).draw(np.random.default_rng(seed), SMPLX22)
    y = change.joints(x, SMPLX22)
    before, after = bone_lengths(x, SMPLX22), bone_lengths(y, SMPLX22)
    assert np.allclose(after[:, LEGS], before[:, LEGS])
    feet = [J("left_ankle"), J("left_foot"), J("right_ankle"), J("right_foot")]
    assert np.allclose(y[:, feet, 2], x[:, feet, 2])
    assert np.allclose(y[:, 0], x[:, 0])
    upper = np.abs(after / before - 1).max(0) > 1e-6
    assert upper.sum() >= 10 and not upper[LEGS].any()
    def hips(z):
        return np.linalg.norm(z[:, J("left_hip"), :2] - z[:, J("right_hip"), :2], axis=-1)
    assert np.allclose(hips(y) / hips(x), hips(y)[0] / hips(x)[0]) and 0.84 < hips(y)[0] / hips(x)[0] < 1.16


def test_changes_vary_over_the_ranges_asked_for():
    g = np.random.default_rng(0)
    changes = [Augment().draw(g, SMPLX22) for _ in range(400)]
    assert 0.4 < np.mean([c.mirror for c in changes]) < 0.6
    s = [c.scale for c in changes]
    assert min(s) >= 0.87 and max(s) <= 1.15 and np.ptp(s) > 0.25
    f = np.concatenate([c.bone_factor for c in changes])
    assert f.min() >= 1 - 2.5 * 0.06 - 1e-9 and f.max() <= 1 + 2.5 * 0.06 + 1e-9 and f.std() > 0.03
    off = Augment.off().draw(g, SMPLX22)
    x = body()
    assert np.allclose(off.joints(x, SMPLX22), x)


def test_contact_points_follow_their_joints_through_mirror_and_scale():
    x = body(frames=5)
    contacts = np.zeros((5, 22, 4))
    contacts[:, J("left_foot"), :3] = x[:, J("left_foot")] + (0.01, 0.02, -0.01)
    contacts[:, J("left_foot"), 3] = 1
    change = BodyChange(mirror=True, scale=1.1, bone_factor=np.ones(21), hip_width=0.0)
    y, c = change.joints(x, SMPLX22), change.contacts(contacts, SMPLX22)
    assert np.all(c[:, J("right_foot"), 3] == 1) and not c[:, J("left_foot"), 3].any()
    assert np.allclose(c[:, J("right_foot"), :3] - y[:, J("right_foot")], np.r_[0.01, -0.02, -0.01] * 1.1)
    assert np.allclose(c[:, J("left_foot"), :3], 0.0)
    pts = np.array([[1.0, 2.0, 0.5]])
    assert np.allclose(change.points(pts), [[1.1, -2.2, 0.55]])


def test_training_items_draw_changes_and_test_items_none(walker):
    seq = walker(frames=120)
    plain = WindowDataset([seq], num_points=300, train=True)
    aug = WindowDataset([seq], num_points=300, train=True, augment=Augment(mirror=0.0))
    test = WindowDataset([seq], num_points=300, train=False, augment=Augment())
    a, b = plain[3]["joints"].numpy(), aug[3]["joints"].numpy()
    assert not np.allclose(bone_lengths(a, SMPLX22), bone_lengths(b, SMPLX22), atol=1e-3)
    raw = seq.joints[test.items[3, 1]:test.items[3, 1] + 90]
    assert np.allclose(test[3]["joints"].numpy() + test[3]["origin"].numpy(), raw, atol=1e-5)
    m = MotionWindows(WindowDataset([seq], num_points=300), augment=Augment(), seed=1)
    lengths = np.array([bone_lengths(m[k]["joints"].numpy()[0], SMPLX22) for k in range(len(m))])
    assert lengths.std(0).max() > 0.01


def test_time_scaling_plays_the_motion_faster_or_slower(walker):
    seq = walker(frames=121)                 # 1 m/s along +x
    fast, slow = time_scaled(seq, 1.2), time_scaled(seq, 0.8)
    assert fast.frames == 101 and slow.frames == 151 and fast.name == "walker_x1.2"
    def speed(s):
        return np.median(np.diff(s.joints[:, 0, 0])) * s.fps
    assert speed(fast) == pytest.approx(1.2, rel=1e-4) and speed(slow) == pytest.approx(0.8, rel=1e-4)
    assert fast.contact_joint_point.shape == fast.joints.shape[:2] and fast.behaviour.shape == (fast.frames,)
    assert np.allclose(time_scaled(seq, 1.0).joints, seq.joints)
    assert is_locomotion(seq) and not is_locomotion(time_scaled(seq, 0.3))
    with pytest.raises(ValueError, match="positive"):
        time_scaled(seq, 0.0)
