"""Keys the animator sets while a forecast is shown reach their own action (blender_data/user_keys.py),
in the real bpy module. Before: such a key went into the forecast action, and Clear, a second Forecast
and Apply dropped it silently."""
from __future__ import annotations

import numpy as np

import blender_scenes as bs


def _key_at(bpy, action, path, index, frame):
    """The value of the key at `frame` on the user's curve (path, index), or None."""
    for fc in bs.all_fcurves(bpy, action):
        if fc.data_path == path and fc.array_index == index:
            for kp in fc.keyframe_points:
                if abs(kp.co[0] - frame) < 1e-4:
                    return kp.co[1]
    return None


def _set_key(bpy, rig, bone, frame, angle):
    from mathutils import Quaternion

    pb = rig.pose.bones[bone]
    pb.rotation_quaternion = Quaternion((0, 0, 1), angle)
    pb.keyframe_insert("rotation_quaternion", frame=frame)
    return pb.path_from_id("rotation_quaternion")


def test_a_key_set_while_the_forecast_is_shown_survives_clear(blender, walk):
    bpy = blender.bpy
    user = walk.animation_data.action
    assert bpy.ops.contact_forecast.forecast(armature=walk.name, frames=30) == {'FINISHED'}
    past = _set_key(bpy, walk, "head", 40, 0.4)            # a bone the walk never keyed, in the past
    future = _set_key(bpy, walk, "left_elbow", 75, 0.3)    # a forecast channel, at a forecast frame
    after = _set_key(bpy, walk, "left_elbow", 110, 0.2)    # after the forecast's last frame

    message = blender.api.clear(bpy.context, walk)

    assert walk.animation_data.action == user
    assert _key_at(bpy, user, past, 3, 40) is not None and np.isclose(_key_at(bpy, user, past, 3, 40), np.sin(0.2))
    assert np.isclose(_key_at(bpy, user, future, 3, 75), np.sin(0.15))
    assert np.isclose(_key_at(bpy, user, after, 3, 110), np.sin(0.1))
    assert " keys set while the forecast was shown moved into the action " in message


def test_the_next_forecast_reads_a_key_set_on_the_current_frame(blender, walk):
    bpy = blender.bpy
    user = walk.animation_data.action
    first = blender.api.forecast(bpy.context, walk)
    path = _set_key(bpy, walk, "spine2", 60, 0.5)            # the animator turns the chest at the current frame

    second = blender.api.forecast(bpy.context, walk)

    assert np.isclose(_key_at(bpy, user, path, 3, 60), np.sin(0.25))
    assert any("moved into the action" in w for w in second.warnings)
    moved = np.abs(second.past_joints[-1] - first.past_joints[-1]).max()
    assert moved > 0.02                                      # the past read has the new pose


def test_apply_keeps_the_users_keys_beside_the_forecast(blender, walk):
    bpy = blender.bpy
    user = walk.animation_data.action
    assert bpy.ops.contact_forecast.forecast(armature=walk.name, frames=30) == {'FINISHED'}
    path = _set_key(bpy, walk, "head", 20, 0.4)

    blender.api.apply(bpy.context, walk)

    assert np.isclose(_key_at(bpy, user, path, 3, 20), np.sin(0.2))


def test_no_key_is_moved_when_the_user_set_none(blender, walk):
    bpy = blender.bpy
    user = walk.animation_data.action
    before = bs.fcurve_snapshot(bpy, user)
    first = blender.api.forecast(bpy.context, walk)
    second = blender.api.forecast(bpy.context, walk)

    assert blender.api.clear(bpy.context, walk) == ""
    assert not any("moved into the action" in w for w in first.warnings + second.warnings)
    assert bs.fcurve_snapshot(bpy, user) == before
