"""The contact cleanup (solve/contacts.py, numpy only): two-bone IK, contact pins, pinned feet."""
from __future__ import annotations

import numpy as np
import pytest

import forecast_rigs
from addon_source import addon_module
from solve_rigs import build_rig, fk, plan_for, posed_basis, solve

rot = addon_module("rig.rotations")
rt = addon_module("solve.contacts")
jm = addon_module("rig.joint_maps")


def test_two_bone_ik_reaches_reachable_targets_and_keeps_lengths():
    g = np.random.default_rng(8)
    root = np.zeros((200, 3))
    mid = np.tile([0, 0, -0.45], (200, 1)) + g.normal(size=(200, 3)) * 0.05
    end = mid + np.tile([0, -0.05, -0.42], (200, 1))
    target = g.normal(size=(200, 3)) * 0.3 + [0, 0, -0.5]
    l1, l2 = np.linalg.norm(mid - root, axis=1), np.linalg.norm(end - mid, axis=1)
    dist = np.linalg.norm(target, axis=1)
    reachable = (dist < l1 + l2 - 1e-3) & (dist > abs(l1 - l2) + 1e-3)

    r_up, r_low = rt.two_bone_ik(root, mid, end, target)
    new_mid = root + np.einsum("nij,nj->ni", r_up, mid - root)
    new_end = new_mid + np.einsum("nij,nj->ni", r_low @ r_up, end - mid)

    assert np.allclose(np.linalg.norm(new_mid - root, axis=1), l1)
    assert np.allclose(np.linalg.norm(new_end - new_mid, axis=1), l2)
    assert np.allclose(new_end[reachable], target[reachable], atol=1e-6)
    far = ~reachable & (np.linalg.norm(target, axis=1) > l1 + l2)
    assert np.allclose(rot.normalize(new_end[far]), rot.normalize(target[far]), atol=1e-6)

def test_a_straight_leg_bends_toward_the_toes():
    root, mid, end = np.zeros(3), np.array([0, 0, -0.45]), np.array([0, 0, -0.9])
    r_up, _ = rt.two_bone_ik(root, mid, end, np.array([0, 0, -0.7]), pole_hint=np.array([0, -1.0, 0]))
    assert (r_up @ (mid - root))[1] < -0.1

def test_contact_pins_hold_one_point_per_run_and_ease_in_and_out():
    flags = np.zeros(20, bool)
    flags[5:12] = True
    flags[14:18] = True
    points = np.zeros((20, 3))
    points[5:12] = [1.0, 0, 0]
    points[8:12] += [0.01, 0.0, 0]          # small wobble of the predicted point: same pin
    points[14:18] = [2.0, 0, 0]
    weights, targets = rt.contact_pins(flags, points, ramp=2)
    assert np.allclose(weights[5:12], 1) and np.allclose(targets[5:12], [1.0, 0, 0])
    assert np.allclose(weights[[3, 4]], [1 / 3, 2 / 3]) and np.allclose(weights[[12, 13]], [2 / 3, 2 / 3])
    assert np.allclose(targets[14:18], [2.0, 0, 0]) and weights[0] == 0 and weights[19] == pytest.approx(1 / 3)

def test_a_contact_point_that_moves_far_starts_a_new_pin():
    flags = np.ones(10, bool)
    points = np.zeros((10, 3))
    points[6:] = [0.5, 0, 0]
    _, targets = rt.contact_pins(flags, points, ramp=0)
    assert np.allclose(targets[:6], 0) and np.allclose(targets[6:], [0.5, 0, 0])

def test_the_contact_cleanup_pins_a_planted_foot_with_its_foot_orientation_kept():
    g = np.random.default_rng(9)
    rig = build_rig(3)
    resolved, plan = plan_for(rig)
    last_basis = posed_basis(rig, g, spread=0.2)
    joints_last = resolved.joints_from_heads(fk(rig, last_basis)[:, :3, 3])
    joints = joints_last[None] + np.linspace(0.01, 0.2, 15)[:, None, None] * [0, -1.0, 0]
    foot = list(forecast_rigs.JOINTS).index("left_foot")
    pin = joints_last[foot] + [0.02, -0.05, 0.03]      # within reach of the leg all along
    pins = [(np.zeros(15), np.zeros((15, 3))) for _ in plan.limbs]
    pins[0] = (np.ones(15), np.tile(pin, (15, 1)))

    _, pose_free, _ = solve(rig, plan, resolved, last_basis, joints)
    _, pose, _ = solve(rig, plan, resolved, last_basis, joints, cleanup_pins=pins)

    toe = pose[:, rig.index("left_foot"), :3, 3]
    assert np.abs(toe - pin).max() < 1e-6
    ankle = rig.index("left_ankle")
    assert np.allclose(pose[:, ankle, :3, :3], pose_free[:, ankle, :3, :3], atol=1e-9)
    right = rig.index("right_foot")
    assert np.allclose(pose[:, right], pose_free[:, right])
