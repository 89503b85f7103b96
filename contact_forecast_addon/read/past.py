"""Reading the rig: its rest state, its evaluated pose, and the past window of joints (bpy).

World space includes the object transform, parenting, constraints and non-unit scale; metres are
Blender units × `unit_settings.scale_length`. The past is sampled at the model's rate (30 fps) by
evaluating the scene at fractional frames, so a 24 or 29.97 fps scene needs no resampling of joints.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import bpy
import numpy as np

from ..blender_data.held_previews import held_previews
from ..errors import ForecastError
from ..rig.arrays import RigArrays
from ..rig.frame_rate import past_frames
from ..rig.joint_maps import ResolvedJointMap


def matrices(collection, prop: str, count: int) -> np.ndarray:
    """foreach_get of 4×4 matrices (column-major in RNA) → [count, 4, 4] row-major float64."""
    buf = np.empty(count * 16, np.float32)
    collection.foreach_get(prop, buf)
    return buf.reshape(count, 4, 4).transpose(0, 2, 1).astype(np.float64)


def rig_arrays(obj) -> RigArrays:
    """The rig's bones, then each leaf bone's tail as "<name>_end" (a BVH's End Site: a foot with no toe)."""
    bones = obj.data.bones
    names = [b.name for b in bones]
    index = {n: i for i, n in enumerate(names)}
    parents = [index[b.parent.name] if b.parent else -1 for b in bones]
    connected = [bool(b.use_connect) for b in bones]
    rest = matrices(bones, "matrix_local", len(bones))
    tails = []
    for i, b in enumerate(bones):
        if not len(b.children) and f"{b.name}_end" not in index:
            m = rest[i].copy()
            m[:3, 3] = tuple(b.tail_local)
            names.append(f"{b.name}_end")
            parents.append(i)
            connected.append(True)
            tails.append(m)
    if tails:
        rest = np.concatenate([rest, np.stack(tails)])
    return RigArrays(names=names, parents=np.array(parents), rest=rest, connected=np.array(connected),
                     real=len(bones))


def metres_per_unit(scene) -> float:
    scale = scene.unit_settings.scale_length
    return float(scale) if scale > 0 else 1.0


def scene_fps(scene) -> float:
    return scene.render.fps / scene.render.fps_base


@dataclass
class RigState:
    """The evaluated pose at one frame (armature space) and the values keyed channels continue from."""
    pose: np.ndarray            # [B, 4, 4]
    basis: np.ndarray           # [B, 4, 4] local (pose bone matrix_basis)
    matrix_world: np.ndarray    # [4, 4]
    rotation_modes: list        # per bone: 'QUATERNION', 'AXIS_ANGLE' or an Euler order
    quaternion: np.ndarray      # [B, 4]
    euler: np.ndarray           # [B, 3]
    axis_angle: np.ndarray      # [B, 4]
    location: np.ndarray        # [B, 3]
    scale: np.ndarray           # [B, 3]


def _values(collection, prop: str, count: int, width: int) -> np.ndarray:
    buf = np.empty(count * width, np.float32)
    collection.foreach_get(prop, buf)
    return buf.reshape(count, width).astype(np.float64)


def read_state(obj, depsgraph) -> RigState:
    ev = obj.evaluated_get(depsgraph)
    pbs = ev.pose.bones
    n = len(pbs)
    return RigState(
        pose=matrices(pbs, "matrix", n), basis=matrices(pbs, "matrix_basis", n),
        matrix_world=np.array(ev.matrix_world, np.float64),
        rotation_modes=[pb.rotation_mode for pb in obj.pose.bones],
        quaternion=_values(pbs, "rotation_quaternion", n, 4), euler=_values(pbs, "rotation_euler", n, 3),
        axis_angle=_values(pbs, "rotation_axis_angle", n, 4), location=_values(pbs, "location", n, 3),
        scale=_values(pbs, "scale", n, 3))


def set_frame(scene, frame: float) -> None:
    whole = math.floor(frame + 1e-9)
    scene.frame_set(int(whole), subframe=max(0.0, float(frame - whole)))


@dataclass
class PastWindow:
    joints: np.ndarray          # [P, J, 3] world space, metres
    frames: np.ndarray          # [P] scene frames read (fractional)
    padded: int                 # model frames before the scene's first frame (repeating its pose)
    state: RigState             # the pose at the current frame
    future_world: np.ndarray    # [K, 4, 4] the object's matrix_world at each forecast scene frame
    metres_per_unit: float


def _check_finite(obj, frame, matrices, bones, world):
    if not np.isfinite(world).all():
        raise ForecastError(f"Armature {obj.name!r} has a NaN or infinite object transform at frame "
                            f"{frame:g}: fix its location, rotation and scale (or its parent's)")
    if abs(np.linalg.det(world[:3, :3])) < 1e-12:
        raise ForecastError(f"Armature {obj.name!r} has zero scale at frame {frame:g}: give it a non-zero scale")
    bad = [b for b in bones if not np.isfinite(matrices[b]).all()]
    if bad:
        names = ", ".join(repr(obj.pose.bones[int(i)].name) for i in bad[:5])
        raise ForecastError(f"Armature {obj.name!r}: bones {names} have NaN or infinite transforms at frame "
                            f"{frame:g}: fix their keys or constraints")


def read_past(context, obj, jmap: ResolvedJointMap, frame: int, past: int, model_fps: float,
              future_count: int, check_bones=None, rig: RigArrays | None = None) -> PastWindow:
    """The `past` joints ending at `frame` (world space, metres), the pose at `frame`, and the object's
    world matrix over the `future_count` scene frames after it. The scene's frame is restored.

    check_bones: bone indices whose pose must be finite (default: the bones the joints are read from).
    rig: `rig_arrays(obj)`, when the caller has it (the map reads the tails of leaf bones too)."""
    scene = context.scene
    frame_before, subframe_before = scene.frame_current, scene.frame_subframe
    fps = scene_fps(scene)
    frames, padded = past_frames(frame, fps, model_fps, past, scene.frame_start)
    scale = metres_per_unit(scene)
    weights = jmap.weights
    used = np.flatnonzero(np.abs(weights).sum(0) > 0)
    n = len(obj.pose.bones)
    rig = rig if rig is not None else rig_arrays(obj)
    check = sorted(b for b in set(used.tolist()) | set(check_bones or ()) if b < n)
    depsgraph = context.evaluated_depsgraph_get()
    joints = np.empty((past,) + (weights.shape[0], 3))
    buf = np.empty(n * 16, np.float32)
    cache: dict[float, np.ndarray] = {}
    with held_previews():                   # the frames read do not rebuild the forecast's previews
        try:
            for k, f in enumerate(frames):
                f = float(f)
                if f not in cache:
                    set_frame(scene, f)
                    ev = obj.evaluated_get(depsgraph)
                    ev.pose.bones.foreach_get("matrix", buf)
                    mats = buf.reshape(n, 4, 4)                                  # column-major: row 3 = translation
                    if rig.real_count < len(rig.names):
                        heads = rig.extend_pose(mats.transpose(0, 2, 1).astype(np.float64))[:, :3, 3]
                    else:
                        heads = mats[:, 3, :3].astype(np.float64)
                    world = np.array(ev.matrix_world, np.float64)
                    _check_finite(obj, f, mats, check, world)
                    heads_world = heads @ world[:3, :3].T + world[:3, 3]
                    cache[f] = jmap.joints_from_heads(heads_world) * scale
                joints[k] = cache[f]
            set_frame(scene, frame)
            state = read_state(obj, depsgraph)
            future = np.broadcast_to(state.matrix_world, (future_count, 4, 4)).copy()
            if _may_move(obj):
                for i in range(future_count):
                    set_frame(scene, frame + 1 + i)
                    future[i] = np.array(obj.evaluated_get(depsgraph).matrix_world, np.float64)
        finally:
            scene.frame_set(frame_before, subframe=subframe_before)
    return PastWindow(joints=joints, frames=frames, padded=padded, state=state, future_world=future,
                      metres_per_unit=scale)


def _may_move(obj) -> bool:
    """Whether the object's world transform can change over time: object-level keys, drivers, NLA
    or constraints on it or any parent (bone keys alone do not move the object)."""
    from ..blender_data.keying import iter_fcurves

    o = obj
    while o is not None:
        if len(o.constraints):
            return True
        ad = o.animation_data
        if ad is not None:
            if len(ad.nla_tracks) or any(not d.data_path.startswith("pose.") for d in ad.drivers):
                return True
            if ad.action is not None and any(not fc.data_path.startswith("pose.") for fc in iter_fcurves(ad.action)):
                return True
        o = o.parent
    return False


def check_bones_can_be_keyed(obj, rig: RigArrays, bones, jmap: ResolvedJointMap, inheritance: bool = True) -> None:
    """Refuse bones whose transform is not theirs to key: constraints, drivers, and (with
    `inheritance`) inheritance the solve does not model. A refusal names every constrained bone."""
    names = [rig.names[b] for b in bones if b < rig.real_count]        # a tail is read, never keyed
    mapped = set(jmap.bones.values()) | set(jmap.spine_chain)
    constrained = []
    for name in names:
        for con in obj.pose.bones[name].constraints:
            if con.enabled and con.influence > 0:
                what = "mapped" if name in mapped else ("a Rigify control" if jmap.spec.rigify
                                                        else "a parent of mapped bones")
                constrained.append(f"{name!r} ({what}) by its {con.type.replace('_', ' ').title()} "
                                   f"constraint {con.name!r}")
    if constrained:
        listed = "; ".join(constrained[:6]) + (f"; and {len(constrained) - 6} more" if len(constrained) > 6 else "")
        raise ForecastError(
            f"Armature {obj.name!r}: bones the forecast must key are driven by constraints Contact Forecast "
            f"cannot drive: {listed}. Mute or remove the constraints, bake the animation, or choose a joint map "
            f"that uses the rig's unconstrained (FK) bones")
    for name in names if inheritance else ():
        bone = obj.data.bones[name]
        if not bone.use_inherit_rotation or bone.inherit_scale != 'FULL':
            raise ForecastError(
                f"Armature {obj.name!r}: bone {name!r} does not inherit its parent's rotation and scale "
                f"(Bone › Relations › Inherit Rotation / Inherit Scale = Full), which the forecast needs")
        if not bone.use_local_location:
            raise ForecastError(f"Armature {obj.name!r}: bone {name!r} has Local Location off; the forecast "
                                f"needs it on (Bone › Relations › Local Location)")
    ad = obj.animation_data
    if ad is not None:
        transforms = ("location", "rotation_quaternion", "rotation_euler", "rotation_axis_angle", "scale")
        paths = {f'pose.bones["{bpy.utils.escape_identifier(n)}"].{t}' for n in names for t in transforms}
        for drv in ad.drivers:
            if drv.data_path in paths and not drv.mute:
                raise ForecastError(f"Armature {obj.name!r}: {drv.data_path}[{drv.array_index}] is set by a driver, "
                                    f"which Contact Forecast cannot drive: remove or mute the driver")
