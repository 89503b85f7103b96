"""A test rig for the numpy solve (rig arrays of the SMPL-X test skeleton with extra bones, its drive
plan, forward kinematics and a solve), shared by the tests of solve/bones.py and solve/contacts.py."""
from __future__ import annotations

import numpy as np

import forecast_rigs
from addon_source import addon_module

rot = addon_module("rig.rotations")
arrays = addon_module("rig.arrays")
jm = addon_module("rig.joint_maps")
bones = addon_module("solve.bones")
contacts = addon_module("solve.contacts")


def angle_between(a, b):
    a, b = rot.normalize(a), rot.normalize(b)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, -1)))


# -- rotations -------------------------------------------------------------------------------------------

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
    order = sorted(range(len(names)), key=lambda i: bone_depth(names[i], dict(zip(names, parents))))
    names = [names[i] for i in order]
    parents = [parents[i] for i in order]
    rest = np.stack([forecast_rigs.bone_matrix(h[n], t[n], g.uniform(-np.pi, np.pi)) for n in names])
    return arrays.RigArrays(names=names, parents=np.array([names.index(p) if p else -1 for p in parents]),
                        rest=rest, connected=np.array([connected[n] for n in names]))

def bone_depth(name, parent_of):
    d = 0
    while parent_of[name]:
        name, d = parent_of[name], d + 1
    return d

def plan_for(rig):
    resolved = jm.bind_joint_map(jm.preset("smplx"), rig, "test rig")
    return resolved, bones.build_drive_plan(resolved, rig, "test rig")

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
    rots = bones.solve_rotations(plan, last_pose, joints_last, joints)
    basis, pose = bones.compose_pose(plan, last_basis, rots, joints[:, 0])
    if cleanup_pins is not None:
        rots = contacts.apply_contact_ik(plan, rots, pose, cleanup_pins)
        basis, pose = bones.compose_pose(plan, last_basis, rots, joints[:, 0])
    return basis, pose, joints_last
