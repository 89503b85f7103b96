"""The solved forecast written as keys: a new forecast action (a copy of the user's, which is kept and
never modified) with the bones' rotation, location and custom-property channels keyed in bulk."""
from __future__ import annotations

import time

import numpy as np

from ..blender_data import keying, ownership
from ..read.nla_past import read_nla_past
from ..rig import rotations
from ..solve import bones
from ..solve.pose import BoneKeys, solve_forecast


def key_forecast(context, prep, window, joints_units, contact_points_m, model_fps, settings, rec,
                 ground_points=None) -> dict:
    """Solve the rig for the prediction and write it into a new forecast action (replacing `rec`'s).
    Returns the fields of the ForecastResult."""
    obj = prep.obj
    try:
        t0 = time.perf_counter()
        keyed, keys = solve_forecast(context, prep, window, joints_units, contact_points_m, model_fps, settings,
                                     ground_points)
        prep.timings["retarget"] = time.perf_counter() - t0
    except BaseException:
        if rec is not None:
            ownership.show_forecast(obj, rec)
        raise
    t1 = time.perf_counter()
    nla = read_nla_past(context, obj, prep.frame)    # before the forecast action is shown
    if rec is not None:
        ownership.remove_forecast(obj)                # a second forecast replaces the first
    key_frames = prep.frame + np.arange(1, prep.count + 1, dtype=np.float64)
    action, bag = ownership.create_forecast_action(obj, prep.frame)
    try:
        channels, user_values, written, baked = write_bone_keys(obj, bag, keys, window.state, prep.frame,
                                                                key_frames, nla)
    except BaseException:
        ownership.remove_forecast(obj)                # leave no half-written forecast behind
        raise
    ownership.finish_record(obj, prep.frame + prep.count, channels, user_values, written, baked)
    prep.timings["keying"] = time.perf_counter() - t1
    mpu = window.metres_per_unit
    return dict(
        armature=obj.name, action=action.name, frame=prep.frame, frames=key_frames,
        joints=keyed, network_joints=joints_units, contact_points=contacts_in_units(contact_points_m, mpu),
        contact_maps=np.zeros(contact_points_m.shape[:2] + (0,)), scene_points=np.zeros((0, 3)),
        past_joints=window.joints / mpu, joint_map=prep.jmap.spec.name, timings=prep.timings,
        warnings=prep.warnings)


def contacts_in_units(cp, mpu):
    """Contact points [..., 4] with x, y, z from metres to scene units."""
    out = np.array(cp, np.float64)
    out[..., :3] /= mpu
    return out


def write_bone_keys(obj, bag, keys: BoneKeys, state, frame, key_frames, nla=None) -> tuple[list, dict, list, list]:
    """Key the transform channels of keys.bones and its custom properties. Returns the channels written
    ("path|index"), for those the user's action does not animate their value before the forecast, the
    values written [channels × key frames, flat] (what tells the user's own keys from the forecast's),
    and the new channels that start with the NLA strips' past (`nla`, read_nla_past's)."""
    import bpy

    existing = {(fc.data_path, fc.array_index) for fc in bag.fcurves}
    channels, user_values, written, baked = [], {}, [], []

    def key(path, index, group, values, current):
        fc = keying.find_fcurve(bag, path, index)
        if fc is None:
            user_values[f"{path}|{index}"] = float(current)
            fc = keying.ensure_fcurve(bag, path, index, group)
            past = None if nla is None else nla.of(obj, path, index)
            if past is not None:                      # the strips' past, not the first key held over it
                keying.add_keys(fc, nla.frames, past, interpolation='LINEAR')
                baked.append(f"{path}|{index}")
        for mod in list(fc.modifiers):
            fc.modifiers.remove(mod)
        keying.replace_after(fc, frame, key_frames, values, float(current))
        channels.append(f"{path}|{index}")
        written.extend(float(v) for v in values)

    for j, b in enumerate(keys.bones):
        pb = obj.pose.bones[obj.data.bones[b].name]
        basis = keys.basis[:, j]
        mode = state.rotation_modes[b]
        r = bones.rotation_of_basis(basis)
        if mode == 'QUATERNION':
            prev = rotations.normalize(state.quaternion[b])
            values = rotations.continuous_quaternions(rotations.matrix_to_quaternion(r), prev)
            write = [("rotation_quaternion", values, state.quaternion[b])]
        elif mode == 'AXIS_ANGLE':
            q = rotations.matrix_to_quaternion(r)
            values = rotations.continuous_axis_angles(q, state.axis_angle[b])
            write = [("rotation_axis_angle", values, state.axis_angle[b])]
        else:
            values = rotations.continuous_eulers(r, state.euler[b], mode)
            write = [("rotation_euler", values, state.euler[b])]
        loc_path, scale_path = pb.path_from_id("location"), pb.path_from_id("scale")
        if b in keys.located or any((loc_path, i) in existing for i in range(3)):
            write.append(("location", basis[:, :3, 3], state.location[b]))
        if any((scale_path, i) in existing for i in range(3)):
            write.append(("scale", np.broadcast_to(state.scale[b], (len(key_frames), 3)), state.scale[b]))
        for prop, values, current in write:
            path = pb.path_from_id(prop)
            for i in range(values.shape[1]):
                key(path, i, pb.name, values[:, i], current[i])
    for bone, prop, values, current in keys.properties:
        path = f'{obj.pose.bones[bone].path_from_id()}["{bpy.utils.escape_identifier(prop)}"]'
        key(path, 0, bone, values, current)
    return channels, user_values, written, baked
