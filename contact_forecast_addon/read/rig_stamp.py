"""What a rig's past is made of, read without evaluating a frame (bpy): Live compares these stamps to
notice that the animator changed the past, in a few milliseconds per look.

A stamp holds every key of the shown action at or before a frame, and the first after it (it shapes
the curve up to the frame): frames, values, handles, interpolation; the curves' mute flags; the
transforms of the bones and of the object that no curve drives (a pose set on them stays, so it is
past); the NLA strips. A pose set on a bone a curve drives is not in it: Blender drops such a pose on
the next frame change, and a forecast would too, so Live waits for its key.
"""
from __future__ import annotations

import numpy as np

from ..blender_data import keying

_OBJECT_PATHS = ("location", "rotation_euler", "rotation_quaternion", "rotation_axis_angle", "scale",
                 "delta_location", "delta_rotation_euler", "delta_rotation_quaternion", "delta_scale")


def _curve_part(fc, frame: float) -> tuple:
    points = fc.keyframe_points
    n = len(points)
    co = np.empty(2 * n, np.float32)
    points.foreach_get("co", co)
    upto = min(n, int(np.searchsorted(co[0::2], frame + 1e-4, side="right")) + 1)
    left, right = np.empty(2 * n, np.float32), np.empty(2 * n, np.float32)
    interpolation = np.empty(n, np.int32)
    points.foreach_get("handle_left", left)
    points.foreach_get("handle_right", right)
    points.foreach_get("interpolation", interpolation)
    return (fc.data_path, fc.array_index, fc.mute, co[:2 * upto].tobytes(), left[:2 * upto].tobytes(),
            right[:2 * upto].tobytes(), interpolation[:upto].tobytes())


def past_stamp(obj, frame: int) -> tuple:
    """The stamp of `obj`'s past up to `frame` (see the module's docstring); equal stamps, equal past."""
    ad = obj.animation_data
    action = None if ad is None else ad.action
    bag = None if action is None else keying.existing_channelbag(obj, action)
    curves = sorted(_curve_part(fc, frame) for fc in (bag.fcurves if bag is not None else ()))
    driven = {c[0] for c in curves}
    pose = []
    if obj.pose is not None:
        bones = obj.pose.bones
        basis = np.empty(16 * len(bones), np.float32)
        bones.foreach_get("matrix_basis", basis)
        prefixes = {p.split('"]', 1)[0] for p in driven if p.startswith('pose.bones["')}
        free = [i for i, pb in enumerate(bones) if f'pose.bones["{pb.name}' not in prefixes]
        pose = basis.reshape(-1, 16)[free].tobytes()
    own = b"" if driven & set(_OBJECT_PATHS) else np.array(obj.matrix_basis, np.float32).tobytes()
    strips = () if ad is None else tuple(
        (track.name, track.mute, strip.name, getattr(strip.action, "name", ""), strip.frame_start, strip.frame_end,
         strip.mute, strip.influence, strip.blend_type)
        for track in ad.nla_tracks for strip in track.strips)
    return (action.name if action is not None else "", tuple(curves), pose, own,
            np.array(obj.matrix_parent_inverse, np.float32).tobytes(), strips)
