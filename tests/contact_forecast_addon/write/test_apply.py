"""Apply (write/apply.py): the forecast baked into the user's own action at a chosen key step."""
from __future__ import annotations

import numpy as np
import pytest

import blender_scenes as bs


def test_apply_bakes_the_forecast_into_the_users_action_at_the_chosen_density(blender, walk):
    bpy = blender.bpy
    user = walk.animation_data.action
    past = np.array([bs.evaluated_heads(bpy, walk, f) for f in (12.5, 40.0, 59.5, 60.0)])
    result = blender.api.forecast(bpy.context, walk, settings=blender.api.ForecastSettings(frames=30))
    keyed = np.array([bs.evaluated_heads(bpy, walk, f) for f in result.frames])

    assert bpy.ops.contact_forecast.apply(armature=walk.name, key_step=1) == {'FINISHED'}

    assert walk.animation_data.action == user and not user.use_fake_user
    assert [x.name for x in bpy.data.actions] == [user.name]
    applied = np.array([bs.evaluated_heads(bpy, walk, f) for f in result.frames])
    assert np.abs(applied - keyed).max() < 1e-4
    assert np.abs(np.array([bs.evaluated_heads(bpy, walk, f) for f in (12.5, 40.0, 59.5, 60.0)]) - past).max() < 1e-5
    # the user's keys after the forecast range are still there
    pelvis = [fc for fc in bs.all_fcurves(bpy, user) if fc.data_path == 'pose.bones["pelvis"].location'][0]
    frames = [kp.co[0] for kp in pelvis.keyframe_points]
    assert 119.0 in frames and 75.0 in frames

def test_apply_with_a_key_step_writes_sparse_keys(blender, walk):
    bpy = blender.bpy
    user = walk.animation_data.action
    bpy.ops.contact_forecast.forecast(armature=walk.name, frames=30)
    bpy.ops.contact_forecast.apply(armature=walk.name, key_step=5)
    curve = [fc for fc in bs.all_fcurves(bpy, user) if fc.data_path == 'pose.bones["left_knee"].rotation_quaternion'][0]
    frames = sorted(kp.co[0] for kp in curve.keyframe_points if 60 < kp.co[0] <= 90)
    assert frames == [65.0, 70.0, 75.0, 80.0, 85.0, 90.0]


def test_apply_on_a_linked_action_is_refused_and_changes_nothing(blender, walk, tmp_path):
    """Before: Apply wrote its keys into the library-linked action, a change held in memory only and gone
    after save and reopen."""
    bpy = blender.bpy
    local = walk.animation_data.action
    local.name = "LibraryWalk"
    library = tmp_path / "walks.blend"
    bpy.data.libraries.write(str(library), {local})
    walk.animation_data.action = None
    bpy.data.actions.remove(local)
    with bpy.data.libraries.load(str(library), link=True) as (_, into):
        into.actions = ["LibraryWalk"]
    linked = into.actions[0]
    walk.animation_data.action = linked
    if getattr(linked, "slots", None):                      # Blender 4.4+: the action's slot for the rig
        walk.animation_data.action_slot = linked.slots[0]
    before = bs.fcurve_snapshot(bpy, linked)
    assert bpy.ops.contact_forecast.forecast(armature=walk.name, frames=30) == {'FINISHED'}
    with pytest.raises(RuntimeError, match="'LibraryWalk' of 'Hero' is linked from .*walks.blend"):
        bpy.ops.contact_forecast.apply(armature=walk.name)
    assert bs.fcurve_snapshot(bpy, linked) == before
    assert walk.animation_data.action not in (None, linked)            # the forecast is still shown
    assert bpy.ops.contact_forecast.clear(armature=walk.name) == {'FINISHED'}
    assert walk.animation_data.action == linked and bs.fcurve_snapshot(bpy, linked) == before


def test_apply_on_a_rig_sharing_its_action_says_which_others_move(blender, walk, capfd):
    """Before: Apply on one of two rigs sharing an action moved the other (1.9 m) without a word."""
    bpy = blender.bpy
    user = walk.animation_data.action
    other = bs.build_rig(bpy, name="Twin")
    other.animation_data_create()
    other.animation_data.action = user
    if getattr(user, "slots", None):                        # Blender 4.4+: the rig's slot of the action
        other.animation_data.action_slot = user.slots[0]
    assert blender.api.sharing_the_action(bpy.context, walk) == ["Twin"]
    assert bpy.ops.contact_forecast.forecast(armature=walk.name, frames=20) == {'FINISHED'}
    assert blender.api.sharing_the_action(bpy.context, walk) == ["Twin"]
    capfd.readouterr()
    assert bpy.ops.contact_forecast.apply(armature=walk.name) == {'FINISHED'}
    assert "The action is shared: 'Twin' moved with it" in "".join(capfd.readouterr())
    assert blender.api.sharing_the_action(bpy.context, other) == ["Hero"]
