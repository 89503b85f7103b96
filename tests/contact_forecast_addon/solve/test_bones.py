"""The joints → bones solve (solve/bones.py, numpy only): every driven bone points at its predicted child,
the root lands exactly, the last pose is kept, and hierarchies the solve cannot drive are refused."""
from __future__ import annotations

import numpy as np
import pytest

from addon_source import addon_module
from solve_rigs import angle_between, build_rig, fk, plan_for, posed_basis, solve

rot = addon_module("rig.rotations")
rt = addon_module("solve.bones")
arrays = addon_module("rig.arrays")
jm = addon_module("rig.joint_maps")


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
    broken = arrays.RigArrays(rig.names, parents, rig.rest, rig.connected)
    resolved = jm.bind_joint_map(jm.preset("smplx"), broken, "test rig")
    with pytest.raises(jm.ForecastError, match="'left_knee' is not below bone 'left_hip'"):
        rt.build_drive_plan(resolved, broken, "test rig")

def test_the_pelvis_is_moved_through_its_nearest_unconnected_ancestor():
    rig = build_rig()
    connected = rig.connected.copy()
    connected[rig.index("pelvis")] = True
    rig2 = arrays.RigArrays(rig.names, rig.parents, rig.rest, connected)
    _, plan = plan_for(rig2)
    assert rig2.names[plan.location_bone] == "root"
    connected[rig.index("root")] = True
    with pytest.raises(jm.ForecastError, match="cannot be moved"):
        plan_for(arrays.RigArrays(rig.names, rig.parents, rig.rest, connected))


# -- IK and contact pins --------------------------------------------------------------------------------------

def test_blending_continues_the_last_step_and_leaves_later_frames_alone():
    g = np.random.default_rng(10)
    past = np.cumsum(g.normal(size=(30, 22, 3)) * 0.01, axis=0)
    forecast = past[-1] + 0.5 + np.cumsum(g.normal(size=(60, 22, 3)) * 0.01, axis=0)
    out = rt.blend_from_past(past, forecast, frames=8)
    assert np.allclose(out[0] - past[-1], past[-1] - past[-2])
    assert np.allclose(out[8:], forecast[8:])
