"""Apply: the forecast baked into the user's own action at a chosen key step, then cleared."""
from __future__ import annotations

import numpy as np

from ..blender_data import keying, ownership, user_keys
from ..errors import ForecastError
from ..read.armature import armature_object


def objects_sharing_action(armature) -> list[str]:
    """The other objects that the forecast's Apply moves too: those animated by the same user action."""
    import bpy

    obj = armature_object(armature)
    user = ownership.user_action(obj)
    if user is None:
        return []
    return sorted(o.name for o in bpy.data.objects if o != obj and ownership.user_action(o) == user)


def apply_forecast(armature, key_step: int = 1) -> int:
    """Write the forecast into the user's own action (a key every `key_step` frames, and on the
    last frame), with the keys the user set while it was shown, then clear it. Returns how many forecast
    keys were written. Creates the user's action when the rig had none."""
    import bpy

    obj = armature_object(armature)
    rec = ownership.record_of(obj)
    if rec is None:
        raise ForecastError(f"Armature {obj.name!r} shows no forecast: there is nothing to apply")
    if key_step < 1:
        raise ForecastError(f"The key step must be 1 or more frames (got {key_step})")
    if rec.forecast_action is None:
        raise ForecastError(f"The forecast action of {obj.name!r} was deleted: forecast again, then apply")
    user = rec.user_action
    if user is not None and user.library is not None:
        raise ForecastError(f"The action {user.name!r} of {obj.name!r} is linked from {user.library.filepath} "
                            f"and cannot be changed in this file: make it local (Object > Relations > Make "
                            f"Local) or apply in the file it comes from. The forecast is still shown")
    source = keying.existing_channelbag(obj, rec.forecast_action)
    curves = {}
    for entry in rec.channels:
        path, _, index = entry.rpartition("|")
        fc = keying.find_fcurve(source, path, int(index))
        if fc is None:
            continue
        x, y = keying.key_points(fc)
        pick = (x > rec.frame + 1e-6) & (x <= rec.end + 1e-6)
        pick &= (np.abs((x - rec.frame) % key_step) < 1e-6) | (np.abs(x - rec.end) < 1e-6)
        past = x <= rec.frame + 1e-6 if entry in (rec.baked or ()) else np.zeros(len(x), bool)
        curves[(path, int(index))] = (x[past], y[past], x[pick], y[pick], fc.evaluate(rec.frame))
    kept = user_keys.user_keys(obj)                  # keys the user set while the forecast was shown
    ownership.remove_forecast(obj)
    if user is None:
        user = bpy.data.actions.new(f"{obj.name}Action")
        keying.assign_action(obj, user)
        if len(obj.animation_data.nla_tracks):       # over NLA strips: no hold of the first key over the past
            obj.animation_data.action_extrapolation = 'HOLD_FORWARD'
    bag = keying.channelbag(obj, user)
    written = 0
    for (path, index), (px, py, x, y, at_frame) in curves.items():
        fc = keying.ensure_fcurve(bag, path, index, keying.bone_group(path))
        if len(fc.keyframe_points) == 0 and len(px):
            keying.add_keys(fc, px, py, interpolation='LINEAR')   # the NLA strips' past, as it was shown
        elif len(fc.keyframe_points) == 0:
            kp = fc.keyframe_points.insert(rec.frame, at_frame)
            kp.interpolation = 'BEZIER'
        else:
            keying.cut_after(fc, rec.frame, until=rec.end)
        keying.add_keys(fc, x, y)
        written += len(x)
    user_keys.put_keys(bag, kept)
    return written
