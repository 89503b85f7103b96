"""Rigs as studios deliver them, for the bpy tests: CMU BVH files through Blender's own BVH importer,
and a Unity-named rig whose rest pose runs every limb and the spine straight up (one axis), posed
only through its bones' rotations into the walk of the test character."""
from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest

import blender_scenes as bs
import forecast_rigs

CMU_UNIT = 0.0254 / 0.45           # metres per CMU length unit
UNITY_CENTRE = {"pelvis": "Hips", "spine1": "Spine", "spine2": "Chest", "spine3": "UpperChest", "neck": "Neck",
                "head": "Head"}
UNITY_SIDE = {"hip": "UpperLeg", "knee": "LowerLeg", "ankle": "Foot", "foot": "Toes", "collar": "Shoulder",
              "shoulder": "UpperArm", "elbow": "LowerArm", "wrist": "Hand"}
BRANCHES = ("pelvis", "spine3")   # their children keep their true offsets; every other bone runs up


def cmu_folder() -> Path:
    from blender_env import REPO_ROOT

    folder = REPO_ROOT.parent / "shared" / "data" / "cmu"
    if not (folder / "INDEX.md").exists():
        pytest.skip(f"the CMU motion capture is not at {folder} (it lives outside the repository, "
                    f"in the shared data folder)")
    return folder


def import_cmu_bvh(bpy, clip: str, folder: Path, scale: float = CMU_UNIT):
    """The armature Blender's BVH importer makes from ../shared/data/cmu/<subject>/<clip>.bvh.gz."""
    import addon_utils

    addon_utils.enable("io_anim_bvh", default_set=True)
    path = folder / f"{clip}.bvh"
    path.write_bytes(gzip.decompress((cmu_folder() / clip.split("_")[0] / f"{clip}.bvh.gz").read_bytes()))
    bpy.ops.import_anim.bvh(filepath=str(path), global_scale=scale, frame_start=1, use_fps_scale=False,
                            update_scene_duration=True)
    return bpy.context.view_layer.objects.active


def unity_names() -> dict:
    out = {}
    for j in forecast_rigs.JOINTS:
        if j in UNITY_CENTRE:
            out[j] = UNITY_CENTRE[j]
        else:
            side, part = j.split("_", 1)
            out[j] = f"{UNITY_SIDE[part]}_{side[0].upper()}"
    return out


def one_axis_rest() -> np.ndarray:
    """[22, 3] rest heads: each bone starts its bone length straight above its parent's head, except the
    pelvis's and the chest's children (hips, spine, neck, collars), which keep their true offsets."""
    true = forecast_rigs.rest_joints()
    out = true.copy()
    for i, p in enumerate(forecast_rigs.PARENTS):
        if p >= 0:
            parent = forecast_rigs.JOINTS[p]
            offset = true[i] - true[p] if parent in BRANCHES else [0, 0, np.linalg.norm(true[i] - true[p])]
            out[i] = out[p] + offset
    return out


def _kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation R [3, 3] with R @ a[k] ≈ b[k] (rows a, b [N, 3]); the nearest turn for one pair."""
    if len(a) == 1:
        u, v = a[0] / np.linalg.norm(a[0]), b[0] / np.linalg.norm(b[0])
        axis = np.cross(u, v)
        if np.linalg.norm(axis) < 1e-9:                       # parallel or opposite: any perpendicular axis
            axis = np.cross(u, [1.0, 0, 0] if abs(u[0]) < 0.9 else [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        angle = np.arctan2(np.linalg.norm(np.cross(u, v)), u @ v)
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
    u, _, vt = np.linalg.svd(b.T @ a)
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1, 1, d]) @ vt


def build_one_axis_unity_rig(bpy, name="Avatar", frames=range(1, 121, 2)):
    """A Unity-named armature with the one-axis rest, keyed (rotations, and the hips' location) so that
    its joints walk as the test character's do."""
    from mathutils import Matrix

    ref = bs.build_rig(bpy, name="Reference")
    bs.key_walk(bpy, ref, frames=frames)
    walk = {f: bs.evaluated_heads(bpy, ref, f) for f in frames}
    bpy.data.objects.remove(ref)
    names = unity_names()
    arm = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    heads = one_axis_rest()
    bpy.ops.object.mode_set(mode='EDIT')
    for i, j in enumerate(forecast_rigs.JOINTS):
        eb = arm.edit_bones.new(names[j])
        eb.head, eb.tail = heads[i], heads[i] + [0, 0, 0.05]
    for i, j in enumerate(forecast_rigs.JOINTS):
        if forecast_rigs.PARENTS[i] >= 0:
            arm.edit_bones[names[j]].parent = arm.edit_bones[names[forecast_rigs.JOINTS[forecast_rigs.PARENTS[i]]]]
    bpy.ops.object.mode_set(mode='OBJECT')
    rest = {j: np.array(arm.bones[names[j]].matrix_local) for j in forecast_rigs.JOINTS}
    children = {j: [c for c, p in zip(forecast_rigs.JOINTS, forecast_rigs.PARENTS) if p >= 0
                    and forecast_rigs.JOINTS[p] == j] for j in forecast_rigs.JOINTS}
    idx = forecast_rigs.JOINTS.index
    for f, target in walk.items():
        pose = {}
        for i, j in enumerate(forecast_rigs.JOINTS):              # parents come first
            p = forecast_rigs.PARENTS[i]
            frame = pose[forecast_rigs.JOINTS[p]] @ np.linalg.inv(rest[forecast_rigs.JOINTS[p]]) @ rest[j] \
                if p >= 0 else rest[j].copy()
            head = target[i] if p < 0 else frame[:3, 3]
            kids = children[j]
            turn = np.eye(3) if not kids else _kabsch(
                np.array([heads[idx(c)] - heads[i] for c in kids]), np.array([target[idx(c)] - head for c in kids]))
            m = np.eye(4)
            m[:3, :3], m[:3, 3] = turn @ rest[j][:3, :3], head
            pose[j] = m
            pb = obj.pose.bones[names[j]]
            pb.rotation_mode = 'QUATERNION'
            basis = Matrix((np.linalg.inv(frame) @ m).tolist())
            pb.rotation_quaternion = basis.to_quaternion()
            pb.keyframe_insert("rotation_quaternion", frame=f)
            if p < 0:
                pb.location = basis.to_translation()
                pb.keyframe_insert("location", frame=f)
    return obj, names
