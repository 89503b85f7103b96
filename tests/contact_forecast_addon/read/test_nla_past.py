"""The past the user sees never changes on a rig animated through NLA strips, in the real bpy module:
with the forecast shown and after Apply, with an active action on top of the strips and without one.
Before: with an action on top, the walk strip's past moved by up to 2.7 m while the forecast was shown
and Apply made that permanent; with strips alone, Apply held its first key over the past."""
from __future__ import annotations

import numpy as np
import pytest

import blender_scenes as bs

PAST_FRAMES = (5, 20, 33, 47, 59, 60)


def _walk_in_a_strip(bpy, rig, with_action_on_top: bool):
    ad = rig.animation_data
    walk = ad.action
    track = ad.nla_tracks.new()
    track.strips.new("walk", 1, walk)
    ad.action = None
    if with_action_on_top:                      # the animator's layer: the head turns, nothing else
        from mathutils import Quaternion

        pb = rig.pose.bones["head"]
        for frame, angle in ((1, 0.0), (120, 0.6)):
            pb.rotation_quaternion = Quaternion((0, 0, 1), angle)
            pb.keyframe_insert("rotation_quaternion", frame=frame)
    bpy.context.scene.frame_set(60)


def _past(bpy, rig):
    return np.array([bs.evaluated_heads(bpy, rig, f) for f in PAST_FRAMES])


@pytest.mark.parametrize("on_top", [True, False], ids=["action on top of the strip", "strip alone"])
def test_the_past_of_a_rig_in_nla_strips_never_moves(blender, walk, on_top):
    bpy = blender.bpy
    _walk_in_a_strip(bpy, walk, on_top)
    before = _past(bpy, walk)
    assert np.ptp(before[:, 0, 1]) > 0.5           # the strip walks the root

    assert bpy.ops.contact_forecast.forecast(armature=walk.name) == {'FINISHED'}
    shown = _past(bpy, walk)
    bpy.context.scene.frame_set(60)
    assert bpy.ops.contact_forecast.apply(armature=walk.name) == {'FINISHED'}
    applied = _past(bpy, walk)

    assert np.abs(shown - before).max() < 1e-4
    assert np.abs(applied - before).max() < 1e-4
    assert len(walk.animation_data.nla_tracks) == 1           # the strip is the user's, untouched
