"""Scenes for the bpy tests, built in code: an SMPL-X-named armature with a keyed walk, floors,
small randomly initialised checkpoints, and snapshots of what a forecast must not change."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

import forecast_rigs

SMPLX_NAMES = {j: j for j in forecast_rigs.JOINTS}
MIXAMO_SIDE = {"hip": "UpLeg", "knee": "Leg", "ankle": "Foot", "foot": "ToeBase", "collar": "Shoulder",
               "shoulder": "Arm", "elbow": "ForeArm", "wrist": "Hand"}
MIXAMO_CENTRE = {"pelvis": "Hips", "spine1": "Spine", "spine2": "Spine1", "spine3": "Spine2",
                 "neck": "Neck", "head": "Head"}


def mixamo_names(prefix="mixamorig:"):
    out = {}
    for j in forecast_rigs.JOINTS:
        if j in MIXAMO_CENTRE:
            out[j] = prefix + MIXAMO_CENTRE[j]
        else:
            side, part = j.split("_", 1)
            out[j] = prefix + ("Left" if side == "left" else "Right") + MIXAMO_SIDE[part]
    return out


def build_rig(bpy, name="Hero", names=None, rotation_mode='QUATERNION', root_bone=False, collection=None):
    """An armature object with the 22 test joints as bones (heads at the joints), connected along
    the limbs, with varied bone rolls; optionally a 'root' bone at the floor above the pelvis."""
    names = names or SMPLX_NAMES
    arm = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm)
    (collection or bpy.context.scene.collection).objects.link(obj)
    heads = forecast_rigs.rest_joints()
    tails = forecast_rigs.bone_tails(heads)
    view_layer = bpy.context.view_layer
    view_layer.objects.active = obj
    obj.select_set(True)
    bpy.ops.object.mode_set(mode='EDIT')
    bones = {}
    if root_bone:
        root = arm.edit_bones.new("root")
        root.head, root.tail = (0, 0, 0), (0, -0.25, 0)
    for i, joint in enumerate(forecast_rigs.JOINTS):
        eb = arm.edit_bones.new(names[joint])
        eb.head, eb.tail = heads[i], tails[i]
        eb.roll = 0.3 * i
        bones[joint] = eb
    for i, joint in enumerate(forecast_rigs.JOINTS):
        p = forecast_rigs.PARENTS[i]
        if p >= 0:
            parent = forecast_rigs.JOINTS[p]
            bones[joint].parent = bones[parent]
            # limb chains are connected, as most rigs have them
            bones[joint].use_connect = forecast_rigs.PRIMARY.get(parent) == joint and joint not in ("spine1",)
        elif root_bone:
            bones[joint].parent = arm.edit_bones["root"]
    bpy.ops.object.mode_set(mode='OBJECT')
    for pb in obj.pose.bones:
        pb.rotation_mode = rotation_mode
    return obj


def walk_scene(bpy):
    """A 30 fps scene: the test character walking on a floor, at frame 60. Returns the rig."""
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 30, 1.0
    scene.frame_start, scene.frame_end = 1, 200
    rig = build_rig(bpy)
    key_walk(bpy, rig)
    add_floor(bpy)
    scene.frame_set(60)
    return rig


def key_walk(bpy, obj, names=None, frames=range(1, 121, 2), fps=None, speed=1.2, interpolation=None):
    """Key a simple walk (keyframe_insert, independent of the add-on's keying) at `frames`.

    Motion is defined in seconds, so the same walk is keyed at any scene frame rate."""
    names = names or SMPLX_NAMES
    scene = bpy.context.scene
    fps = fps or scene.render.fps / scene.render.fps_base
    from mathutils import Quaternion, Vector

    t = np.array([f / fps for f in frames])
    walk = forecast_rigs.walk_pose(t, speed)
    pbs = obj.pose.bones
    swings = [("left_hip", walk["hip"]), ("right_hip", -walk["hip"]), ("left_knee", walk["knee"]),
              ("right_knee", np.roll(walk["knee"], len(t) // 4)), ("left_shoulder", -walk["arm"]),
              ("right_shoulder", walk["arm"]), ("left_elbow", walk["elbow"]), ("right_elbow", walk["elbow"]),
              ("spine2", 0.1 * walk["arm"])]
    pelvis = pbs[names["pelvis"]]
    to_local = pelvis.bone.matrix_local.to_3x3().transposed()    # armature-space offset → bone's rest axes
    for k, f in enumerate(frames):
        pelvis.location = to_local @ Vector(walk["root"][k])
        pelvis.keyframe_insert("location", frame=f)
        for joint, angles in swings:
            pb = pbs[names[joint]]
            q = Quaternion((1, 0, 0), float(angles[k]))
            if pb.rotation_mode == 'QUATERNION':
                pb.rotation_quaternion = q
                pb.keyframe_insert("rotation_quaternion", frame=f)
            elif pb.rotation_mode == 'AXIS_ANGLE':
                axis, angle = q.to_axis_angle()
                pb.rotation_axis_angle = (angle, *axis)
                pb.keyframe_insert("rotation_axis_angle", frame=f)
            else:
                pb.rotation_euler = q.to_euler(pb.rotation_mode)
                pb.keyframe_insert("rotation_euler", frame=f)
    if interpolation:
        for fc in all_fcurves(bpy, obj.animation_data.action):
            for kp in fc.keyframe_points:
                kp.interpolation = interpolation


def add_floor(bpy, size=20.0, name="Floor", z=0.0, subdivisions=0, collection=None):
    mesh = bpy.data.meshes.new(name)
    n = subdivisions + 2
    xs = np.linspace(-size / 2, size / 2, n)
    verts = [(x, y, z) for y in xs for x in xs]
    faces = [(r * n + c, r * n + c + 1, (r + 1) * n + c + 1, (r + 1) * n + c)
             for r in range(n - 1) for c in range(n - 1)]
    mesh.from_pydata(verts, [], faces)
    obj = bpy.data.objects.new(name, mesh)
    (collection or bpy.context.scene.collection).objects.link(obj)
    return obj


def add_box(bpy, name, centre, size, collection=None):
    bm_verts = [(centre[0] + sx * size[0] / 2, centre[1] + sy * size[1] / 2, centre[2] + sz * size[2] / 2)
                for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(bm_verts, [], faces)
    obj = bpy.data.objects.new(name, mesh)
    (collection or bpy.context.scene.collection).objects.link(obj)
    return obj


def all_fcurves(bpy, action):
    if not hasattr(action, "layers"):
        return list(action.fcurves)
    return [fc for layer in action.layers for strip in layer.strips for bag in strip.channelbags
            for fc in bag.fcurves]


def fcurve_snapshot(bpy, action) -> dict:
    """Everything about an action's F-curves a forecast must not change."""
    out = {}
    for fc in all_fcurves(bpy, action):
        n = len(fc.keyframe_points)
        arrays = {}
        for prop, width, dtype in (("co", 2, np.float64), ("handle_left", 2, np.float64),
                                   ("handle_right", 2, np.float64), ("interpolation", 1, np.int32),
                                   ("handle_left_type", 1, np.int32), ("handle_right_type", 1, np.int32)):
            buf = np.empty(n * width, dtype)
            fc.keyframe_points.foreach_get(prop, buf)
            arrays[prop] = [x if x == x else "nan" for x in buf.tolist()]     # NaN-safe comparison
        out[(fc.data_path, fc.array_index)] = arrays
    return out


def write_checkpoints(folder: Path, num_points: int = 256, seed: int = 0) -> tuple[Path, Path]:
    """Small randomly initialised contact and motion checkpoints (the model's lite networks), written
    without torch (the LTS test environments have none): PyTorch's default initialisation drawn with
    numpy, in the layout torch's state_dict has (`model.engine.state_layout`)."""
    from model.checkpoint import CheckpointMeta, save_checkpoint
    from model.configs import ContactNetConfig, MotionNetConfig
    from model.engine import state_layout

    rng = np.random.default_rng(seed)
    configs = {"contact": ContactNetConfig.lite(), "motion": MotionNetConfig.lite()}
    # the residual heads start near zero (model.layers.init_small)
    small = {"contact": ("out_mlp.2",), "motion": ("g_w4", "out_mlp")}
    paths = folder / "contact.safetensors", folder / "motion.safetensors"
    for path, (stage, config) in zip(paths, configs.items()):
        layout = state_layout(config)
        state = {name: initial_value(name, shape, layout, rng, small[stage]) for name, shape in layout.items()}
        save_checkpoint(path, state, CheckpointMeta(stage=stage, config=config.to_dict(), skeleton="smplx22",
                                                    num_points=num_points))
    return paths


def initial_value(name: str, shape: tuple, layout: dict, rng, small: tuple) -> np.ndarray:
    """What torch.nn initialises an array to: batch norms at identity, GRUs and layers uniform within
    1/sqrt(fan-in) (biases by their layer's fan-in), the `small` layers normal with std 1e-4 and no bias."""
    prefix, _, leaf = name.rpartition(".")
    if leaf == "num_batches_tracked":
        return np.zeros((), np.int64)
    if f"{prefix}.running_mean" in layout:                     # a BatchNorm
        return np.ones(shape, np.float32) if leaf in ("weight", "running_var") else np.zeros(shape, np.float32)
    if prefix in small:
        return (rng.normal(size=shape) * 1e-4 if leaf == "weight" else np.zeros(shape)).astype(np.float32)
    if leaf.startswith(("weight_", "bias_")):                  # GRU gates: 1/sqrt(hidden)
        fan_in = layout[f"{prefix}.{leaf.replace('bias_', 'weight_').replace('weight_ih', 'weight_hh')}"][1]
    else:
        fan_in = int(np.prod(layout[f"{prefix}.weight"][1:]))
    bound = 1.0 / np.sqrt(fan_in)
    return rng.uniform(-bound, bound, size=shape).astype(np.float32)


def evaluated_heads(bpy, obj, frame, names=None) -> np.ndarray:
    """World-space heads [22, 3] of the mapped bones at a (fractional) frame, read with mathutils."""
    names = names or SMPLX_NAMES
    scene = bpy.context.scene
    whole = math.floor(frame + 1e-9)
    scene.frame_set(int(whole), subframe=float(frame - whole))
    mw = obj.matrix_world
    return np.array([tuple(mw @ obj.pose.bones[names[j]].head) for j in forecast_rigs.JOINTS])


def chosen_weights(blender, folder, num_points):
    """Small random checkpoints written to `folder` and chosen in the add-on's preferences; a
    generator for module fixtures (the preferences are reset when it resumes)."""
    contact, motion = write_checkpoints(folder, num_points=num_points)
    prefs = blender.bpy.context.preferences.addons[blender.module].preferences
    prefs.contact_weights, prefs.motion_weights = str(contact), str(motion)
    yield contact, motion
    addon = blender.bpy.context.preferences.addons.get(blender.module)
    if addon is not None:
        addon.preferences.contact_weights = addon.preferences.motion_weights = ""
