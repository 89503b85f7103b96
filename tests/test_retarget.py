"""Retargeting math (numpy only): rotations, the joints → bones solve, IK, contact pins, time."""
from __future__ import annotations

import numpy as np
import pytest

import forecast_rigs
from addon_source import addon_module

rot = addon_module("rotations")
rt = addon_module("retarget")
jm = addon_module("joint_maps")


def random_rotations(g, n):
    q = g.normal(size=(n, 4))
    return rot.quaternion_to_matrix(q)


def angle_between(a, b):
    a, b = rot.normalize(a), rot.normalize(b)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, -1)))


# -- rotations -------------------------------------------------------------------------------------------

@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_euler_round_trip_for_every_order(order):
    m = random_rotations(np.random.default_rng(1), 200)
    e = rot.matrix_to_euler(m, order)
    assert np.allclose(rot.euler_to_matrix(e, order), m, atol=1e-9)


def test_euler_mode_xyz_applies_x_first():
    e = np.array([0.3, -0.4, 1.1])
    rx, ry, rz = (rot.axis_angle_matrix(np.eye(3)[i], e[i]) for i in range(3))
    assert np.allclose(rot.euler_to_matrix(e, "XYZ"), rz @ ry @ rx)
    assert np.allclose(rot.euler_to_matrix(e, "ZYX"), rx @ ry @ rz)


def test_euler_in_gimbal_lock_round_trips():
    m = rot.euler_to_matrix(np.array([0.4, np.pi / 2, 0.3]), "XYZ")
    assert np.allclose(rot.euler_to_matrix(rot.matrix_to_euler(m, "XYZ"), "XYZ"), m, atol=1e-9)


def test_continuous_eulers_never_jump_through_a_full_turn():
    # A bone spinning about Z through several turns: the keyed angle keeps growing, no ±2π jumps.
    angles = np.linspace(0, 5 * np.pi, 80)
    m = rot.axis_angle_matrix(np.broadcast_to([0, 0, 1.0], (80, 3)), angles)
    e = rot.continuous_eulers(m, previous=np.zeros(3), order="XYZ")
    assert np.allclose(e[:, 2], angles, atol=1e-9)
    assert np.abs(np.diff(e, axis=0)).max() < 0.25


def test_compatible_euler_picks_the_solution_nearest_the_previous_value():
    g = np.random.default_rng(2)
    for order in rot.EULER_ORDERS:
        m = random_rotations(g, 50)
        previous = g.uniform(-7, 7, size=(50, 3))
        e = rot.compatible_euler(rot.matrix_to_euler(m, order), previous, order)
        assert np.allclose(rot.euler_to_matrix(e, order), m, atol=1e-9)
        # No 2π offset of any component brings it closer.
        for axis in range(3):
            for k in (-1, 1):
                alt = e.copy()
                alt[:, axis] += 2 * np.pi * k
                assert (np.abs(e - previous).sum(1) <= np.abs(alt - previous).sum(1) + 1e-9).all()


def test_quaternions_round_trip_and_stay_in_one_hemisphere():
    g = np.random.default_rng(3)
    m = random_rotations(g, 100)
    q = rot.matrix_to_quaternion(m)
    assert np.allclose(rot.quaternion_to_matrix(q), m, atol=1e-9)
    path = rot.matrix_to_quaternion(rot.axis_angle_matrix(np.broadcast_to([0, 1.0, 0], (60, 3)),
                                                           np.linspace(0, 4 * np.pi, 60)))
    cont = rot.continuous_quaternions(path, previous=np.array([1.0, 0, 0, 0]))
    assert (np.sum(cont[1:] * cont[:-1], -1) > 0).all() and cont[0] @ [1, 0, 0, 0] > 0


def test_axis_angles_change_smoothly():
    angles = np.linspace(-3, 3, 40)
    q = rot.matrix_to_quaternion(rot.axis_angle_matrix(np.broadcast_to([1.0, 0, 0], (40, 3)), angles))
    aa = rot.continuous_axis_angles(q, previous=np.array([-3.0, 1, 0, 0]))
    assert np.allclose(aa[:, 0] * aa[:, 1], angles, atol=1e-9)
    assert np.abs(np.diff(aa, axis=0)).max() < 0.2


def test_rotation_between_turns_one_direction_into_another_even_when_opposite():
    g = np.random.default_rng(4)
    a, b = g.normal(size=(100, 3)), g.normal(size=(100, 3))
    b[0] = -a[0]
    b[1] = a[1]
    r = rot.rotation_between(a, b)
    assert np.allclose(np.einsum("nij,nj->ni", r, rot.normalize(a)), rot.normalize(b), atol=1e-9)
    assert np.allclose(r @ np.swapaxes(r, 1, 2), np.eye(3), atol=1e-9)


# -- a test rig in numpy -------------------------------------------------------------------------------

EXTRA = (  # (name, parent, head, tail, connected): a floor root, an arm twist bone, a finger
    ("root", None, (0, 0, 0), (0, -0.2, 0), False),
    ("left_arm_twist", "left_shoulder", None, None, True),
    ("left_index1", "left_wrist", (0.76, 0, 1.42), (0.80, 0, 1.42), False),
)


def build_rig(seed=0):
    """RigArrays of the SMPL-X test skeleton with random bone rolls, a root bone above the pelvis,
    a twist bone splitting the left upper arm and a finger below the left hand."""
    g = np.random.default_rng(seed)
    heads = forecast_rigs.rest_joints()
    tails = forecast_rigs.bone_tails(heads)
    names = list(forecast_rigs.JOINTS)
    parents = [forecast_rigs.JOINTS[p] if p >= 0 else None for p in forecast_rigs.PARENTS]
    h = {n: heads[i] for i, n in enumerate(names)}
    t = {n: tails[i] for i, n in enumerate(names)}
    connected = {n: False for n in names}
    parents[0] = "root"
    for name, parent, head, tail, conn in EXTRA:
        if name == "left_arm_twist":
            mid = 0.5 * (h["left_shoulder"] + h["left_elbow"])
            head, tail = mid, h["left_elbow"]
            t["left_shoulder"] = mid
        names.append(name)
        parents.append(parent)
        h[name], t[name], connected[name] = np.array(head, float), np.array(tail, float), conn
    # the elbow now hangs below the twist bone
    parents[names.index("left_elbow")] = "left_arm_twist"
    order = sorted(range(len(names)), key=lambda i: _depth(names[i], dict(zip(names, parents))))
    names = [names[i] for i in order]
    parents = [parents[i] for i in order]
    rest = np.stack([forecast_rigs.bone_matrix(h[n], t[n], g.uniform(-np.pi, np.pi)) for n in names])
    return rt.RigArrays(names=names, parents=np.array([names.index(p) if p else -1 for p in parents]),
                        rest=rest, connected=np.array([connected[n] for n in names]))


def _depth(name, parent_of):
    d = 0
    while parent_of[name]:
        name, d = parent_of[name], d + 1
    return d


def plan_for(rig):
    desc = jm.RigDescription(rig.names, list(rig.parents), rig.rest[:, :3, 3])
    resolved = jm.resolve_joint_map(jm.preset("smplx"), desc, "test rig")
    return resolved, rt.build_drive_plan(resolved, rig, "test rig")


def fk(rig, basis):
    """Full forward kinematics [.., B, 4, 4] for local basis matrices [.., B, 4, 4]."""
    pose = np.zeros_like(basis)
    for b in range(len(rig.names)):
        p = rig.parents[b]
        parent = pose[..., p, :, :] if p >= 0 else np.eye(4)
        pose[..., b, :, :] = parent @ rig.rest_relative(b) @ basis[..., b, :, :]
    return pose


def posed_basis(rig, g, spread=0.35):
    basis = np.broadcast_to(np.eye(4), (len(rig.names), 4, 4)).copy()
    for b in range(len(rig.names)):
        basis[b, :3, :3] = rot.axis_angle_matrix(g.normal(size=3), g.uniform(0, spread))
    basis[rig.index("root"), :3, 3] = g.normal(size=3) * 0.3
    return basis


def solve(rig, plan, resolved, last_basis, joints, cleanup_pins=None):
    last_pose = fk(rig, last_basis)
    joints_last = resolved.joints_from_heads(last_pose[:, :3, 3])
    rots = rt.solve_rotations(plan, last_pose, joints_last, joints)
    basis, pose = rt.compose_pose(plan, last_basis, rots, joints[:, 0])
    if cleanup_pins is not None:
        rots = rt.apply_contact_ik(plan, rots, pose, cleanup_pins)
        basis, pose = rt.compose_pose(plan, last_basis, rots, joints[:, 0])
    return basis, pose, joints_last


def test_every_driven_bone_points_at_its_predicted_child_and_the_root_lands_exactly():
    g = np.random.default_rng(5)
    rig = build_rig()
    resolved, plan = plan_for(rig)
    last_basis = posed_basis(rig, g)
    joints_last = resolved.joints_from_heads(fk(rig, last_basis)[:, :3, 3])
    # a "network" that does not keep bone lengths: the last pose, moved, bent and jittered by 4 cm
    joints = joints_last[None] + np.linspace(0, 1, 12)[:, None, None] * [0.3, -0.5, 0.05]
    joints = joints + g.normal(size=joints.shape) * 0.04

    basis, pose, _ = solve(rig, plan, resolved, last_basis, joints)

    full = fk(rig, basis)                           # Blender's formula on what gets keyed
    heads = full[..., :3, 3]
    assert np.allclose(full[:, plan.keyed], pose[:, plan.keyed], atol=1e-9)
    targets = plan.targets(joints)
    tb = {b: i for i, b in enumerate(plan.target_bones)}
    for d in plan.driven:
        got = heads[:, d.primary] - heads[:, d.bone]
        want = targets[:, tb[d.primary]] - targets[:, tb[d.bone]]
        assert angle_between(got, want).max() < 1e-6, rig.names[d.bone]
    assert np.allclose(heads[:, rig.index("pelvis")], joints[:, 0], atol=1e-9)
    # bone lengths are the rig's: every bone's head keeps its rest distance to its parent's head
    # (but the pelvis, which is translated to the predicted root)
    for b in range(len(rig.names)):
        p = rig.parents[b]
        if p >= 0 and b != plan.location_bone:
            rest_len = np.linalg.norm(rig.rest[b, :3, 3] - rig.rest[p, :3, 3])
            assert np.allclose(np.linalg.norm(heads[:, b] - heads[:, p], axis=-1), rest_len, atol=1e-9)
    # rotations stay rotations (no scale or shear creeps into the keyed basis)
    r = basis[:, plan.keyed, :3, :3]
    assert np.allclose(r @ np.swapaxes(r, -1, -2), np.eye(3), atol=1e-9)


def test_a_forecast_that_starts_at_the_last_pose_keeps_it_exactly():
    g = np.random.default_rng(6)
    rig = build_rig(1)
    resolved, plan = plan_for(rig)
    last_basis = posed_basis(rig, g)
    joints_last = resolved.joints_from_heads(fk(rig, last_basis)[:, :3, 3])

    basis, _, _ = solve(rig, plan, resolved, last_basis, joints_last[None])

    assert np.allclose(basis[0, plan.keyed], last_basis[plan.keyed], atol=1e-9)


def test_a_rigidly_turned_body_turns_every_bone_by_the_same_rotation_twist_included():
    g = np.random.default_rng(7)
    rig = build_rig(2)
    resolved, plan = plan_for(rig)
    last_basis = posed_basis(rig, g, spread=0.6)     # elbows and knees bent
    last_pose = fk(rig, last_basis)
    joints_last = resolved.joints_from_heads(last_pose[:, :3, 3])
    turn = rot.axis_angle_matrix(np.array([0.2, 0.1, 1.0]), np.array(1.3))
    centre = joints_last[0]
    joints = ((joints_last - centre) @ turn.T + centre + [0.2, 0, 0])[None]

    basis, pose, _ = solve(rig, plan, resolved, last_basis, joints)

    for d in plan.driven:
        assert np.allclose(pose[0, d.bone, :3, :3], turn @ last_pose[d.bone, :3, :3], atol=1e-6), rig.names[d.bone]
    for b in plan.leaves:   # hands, feet, head keep their local rotation, so they turn with the body
        assert np.allclose(basis[0, b], last_basis[b], atol=1e-9)


def test_joint_map_hierarchy_that_cannot_move_a_child_is_refused():
    rig = build_rig()
    parents = rig.parents.copy()
    parents[rig.index("left_knee")] = rig.index("pelvis")     # knee no longer below the hip
    broken = rt.RigArrays(rig.names, parents, rig.rest, rig.connected)
    desc = jm.RigDescription(broken.names, list(parents), broken.rest[:, :3, 3])
    resolved = jm.resolve_joint_map(jm.preset("smplx"), desc, "test rig")
    with pytest.raises(jm.ForecastError, match="'left_knee' is not below bone 'left_hip'"):
        rt.build_drive_plan(resolved, broken, "test rig")


def test_the_pelvis_is_moved_through_its_nearest_unconnected_ancestor():
    rig = build_rig()
    connected = rig.connected.copy()
    connected[rig.index("pelvis")] = True
    rig2 = rt.RigArrays(rig.names, rig.parents, rig.rest, connected)
    _, plan = plan_for(rig2)
    assert rig2.names[plan.location_bone] == "root"
    connected[rig.index("root")] = True
    with pytest.raises(jm.ForecastError, match="cannot be moved"):
        plan_for(rt.RigArrays(rig.names, rig.parents, rig.rest, connected))


# -- IK and contact pins --------------------------------------------------------------------------------------

def test_two_bone_ik_reaches_reachable_targets_and_keeps_lengths():
    g = np.random.default_rng(8)
    root = np.zeros((200, 3))
    mid = np.tile([0, 0, -0.45], (200, 1)) + g.normal(size=(200, 3)) * 0.05
    end = mid + np.tile([0, -0.05, -0.42], (200, 1))
    target = g.normal(size=(200, 3)) * 0.3 + [0, 0, -0.5]
    l1, l2 = np.linalg.norm(mid - root, axis=1), np.linalg.norm(end - mid, axis=1)
    reachable = (np.linalg.norm(target, axis=1) < l1 + l2 - 1e-3) & (np.linalg.norm(target, axis=1) > abs(l1 - l2) + 1e-3)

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


# -- time -------------------------------------------------------------------------------------------------

def test_blending_continues_the_last_step_and_leaves_later_frames_alone():
    g = np.random.default_rng(10)
    past = np.cumsum(g.normal(size=(30, 22, 3)) * 0.01, axis=0)
    forecast = past[-1] + 0.5 + np.cumsum(g.normal(size=(60, 22, 3)) * 0.01, axis=0)
    out = rt.blend_from_past(past, forecast, frames=8)
    assert np.allclose(out[0] - past[-1], past[-1] - past[-2])
    assert np.allclose(out[8:], forecast[8:])


def test_past_frames_resample_a_24_fps_scene_and_count_the_padding():
    frames, before = rt.past_frames(frame=20, scene_fps=24.0, model_fps=30.0, count=30, first_frame=1)
    assert frames[-1] == 20 and np.allclose(np.diff(frames[-5:]), 0.8)
    assert before == 6 and (frames >= 1).all()
    frames, before = rt.past_frames(100, 30000 / 1001, 30.0, 30, 1)
    assert np.allclose(np.diff(frames), 0.999000999) and before == 0


def test_resampling_a_linear_motion_keeps_it_linear_at_the_scene_rate():
    t = np.arange(1, 61) / 30.0
    forecast = np.stack([t * 1.5, 0 * t, 0 * t], -1)[:, None, :]     # 1.5 m/s along X
    out = rt.resample_forecast(np.zeros((1, 3)), forecast, 30.0, 24.0, 48)
    assert np.allclose(out[:, 0, 0], np.arange(1, 49) / 24.0 * 1.5)
    assert rt.forecast_frame_count(60, 24.0, 30.0) == 48
    assert rt.forecast_frame_count(60, 30000 / 1001, 30.0) == 59


def test_stepped_blocking_is_recognised_and_smooth_motion_is_not():
    t = np.arange(30)
    smooth = np.zeros((30, 22, 3))
    smooth[..., 0] = (t * 0.02)[:, None]
    stepped = smooth.copy()
    stepped[..., 0] = ((t // 4) * 0.08)[:, None]
    assert not rt.looks_stepped(smooth)
    assert rt.looks_stepped(stepped)
    assert not rt.looks_stepped(np.zeros((30, 22, 3)))


def test_body_height_of_the_test_character_is_human():
    joints = forecast_rigs.rest_joints()
    assert 1.5 < rt.body_height(joints) < 1.95
    assert rt.body_height(joints * 100) > 100
