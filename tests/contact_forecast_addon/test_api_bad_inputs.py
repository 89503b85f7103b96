"""Every bad input gets a clear report from the Forecast operator and changes nothing."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

import blender_scenes as bs
from blender_env import run_in_blender


@pytest.fixture(scope="module")
def weights(blender, tmp_path_factory):
    """Small random checkpoints, chosen in the add-on's preferences."""
    yield from bs.chosen_weights(blender, tmp_path_factory.mktemp("weights"), num_points=128)


@pytest.fixture
def shot(walk):
    """The walking test character at frame 60 (conftest), with this module's random weights."""
    return walk


def state(bpy) -> dict:
    """What a refused forecast must leave as it was."""
    out = {"ids": {name: sorted(x.name for x in getattr(bpy.data, name))
                   for name in ("actions", "objects", "meshes", "collections")}}
    for obj in bpy.data.objects:
        ad = obj.animation_data
        out[obj.name] = (None if ad is None else (ad.action.name if ad.action else None),
                         sorted(obj.keys()), tuple(obj.matrix_world.translation))
    for action in bpy.data.actions:
        out["action " + action.name] = (bs.fcurve_snapshot(bpy, action), action.use_fake_user)
    out["frame"] = bpy.context.scene.frame_current
    return out


def refused(bpy, capsys=None, **props):
    """Run the operator; return its result."""
    return bpy.ops.contact_forecast.forecast(**props)


def assert_refused(bpy, message, **props):
    before = state(bpy)
    with pytest.raises(RuntimeError, match=message):
        # Operators called from Python raise RuntimeError carrying their error report.
        bpy.ops.contact_forecast.forecast(**props)
    assert state(bpy) == before


def test_no_armature(blender, shot):
    bpy = blender.bpy
    bpy.context.view_layer.objects.active = None
    assert_refused(bpy, "No armature chosen")


def test_an_object_that_is_not_an_armature(blender, shot):
    bpy = blender.bpy
    assert_refused(bpy, "'Floor' is a mesh object, not an armature", armature="Floor")
    assert_refused(bpy, "no object named 'Nobody'", armature="Nobody")


def test_bones_that_match_no_joint_map(blender, blender_scene, weights):
    bpy = blender.bpy
    names = {j: f"Bone.{i:03d}" for i, j in enumerate(bs.SMPLX_NAMES)}
    rig = bs.build_rig(bpy, names=names)
    bs.add_floor(bpy)
    bpy.context.scene.frame_set(30)
    assert_refused(bpy, "match no joint map preset", armature=rig.name)


def test_a_missing_bone_is_named(blender, blender_scene, weights):
    bpy = blender.bpy
    names = bs.mixamo_names()
    names["left_foot"] = "mixamorig:Bone.012"                # a name that says nothing: no toe is found
    rig = bs.build_rig(bpy, names=names)
    bs.key_walk(bpy, rig, names=names)
    bs.add_floor(bpy)
    bpy.context.scene.frame_set(30)
    assert_refused(bpy, r"no bone for left_foot \('LeftToeBase'\)", armature=rig.name)


@pytest.mark.parametrize("field, value, message", [("prefix", 123, r'"prefix" is 123; it must be a string'),
                                                   ("priority", "high", r'"priority" is "high"; it must be a whole')])
def test_a_joint_map_file_with_a_value_of_the_wrong_type(blender, shot, tmp_path, field, value, message):
    """Before: TypeError / ValueError from forecast() and from the panel's draw() on every redraw."""
    import json

    data = {"skeleton": "smplx22", "joints": dict(bs.SMPLX_NAMES), field: value}
    path = tmp_path / "map.json"
    path.write_text(json.dumps(data))
    assert_refused(blender.bpy, message, armature=shot.name, joint_map=str(path))
    usable, line = blender.api.describe_joint_map(shot, str(path))
    assert not usable and re.search(message, line)


def test_a_joint_map_file_that_is_broken(blender, shot, tmp_path):
    path = tmp_path / "map.json"
    path.write_text("{nope")
    assert_refused(blender.bpy, "is not valid JSON", armature=shot.name, joint_map=str(path))


def test_nan_bone_transforms(blender, shot):
    bpy = blender.bpy
    shot.pose.bones["left_wrist"].rotation_quaternion = (math.nan, 0.0, 0.0, 0.0)
    shot.pose.bones["left_wrist"].keyframe_insert("rotation_quaternion", frame=50)
    bpy.context.scene.frame_set(60)
    assert_refused(bpy, r"bones 'left_wrist'.* NaN or infinite transforms at frame", armature=shot.name)


def test_a_zero_scale_armature(blender, shot):
    shot.scale = (0.0, 0.0, 0.0)
    assert_refused(blender.bpy, "zero scale", armature=shot.name)


def test_nothing_in_the_scene(blender, blender_scene, weights):
    bpy = blender.bpy
    bpy.context.scene.render.fps = 30
    rig = bs.build_rig(bpy)
    bs.key_walk(bpy, rig)
    body = bs.add_box(bpy, "Body", (0, 0, 1), (0.4, 0.3, 1.6))     # the character's own mesh only
    body.modifiers.new("Armature", 'ARMATURE').object = rig
    bpy.context.scene.frame_set(60)
    assert_refused(bpy, "has no visible mesh other than the character 'Hero'", armature=rig.name)


def test_no_past_to_forecast_from(blender, shot):
    bpy = blender.bpy
    bpy.context.scene.frame_set(1)
    assert_refused(bpy, "no past motion to forecast from", armature=shot.name)


def _alone_in(bpy, obj, name):
    """Move obj into a new collection of its own under the scene's; return the collection."""
    coll = bpy.data.collections.new(name)
    bpy.context.scene.collection.children.link(coll)
    for c in list(obj.users_collection):
        c.objects.unlink(obj)
    coll.objects.link(obj)
    return coll


@pytest.mark.parametrize("how", ["object disabled", "collection excluded", "collection disabled", "not in the scene"])
def test_an_armature_the_scene_does_not_evaluate(blender, shot, how):
    """Blender freezes such a rig's pose (0 m of root travel read where it moves 1.16 m): refused."""
    bpy = blender.bpy
    coll = _alone_in(bpy, shot, "Rig only")
    if how == "object disabled":
        shot.hide_viewport = True
        message = "is disabled in viewports"
    elif how == "collection excluded":
        bpy.context.view_layer.layer_collection.children[coll.name].exclude = True
        message = "only in collections excluded from the view layer"
    elif how == "collection disabled":
        coll.hide_viewport = True
        message = "in a collection disabled in viewports"
    else:
        coll.objects.unlink(shot)
        message = "is not in the scene"
    assert_refused(bpy, message + ".* frozen pose", armature=shot.name)


def test_a_hidden_armature_is_still_forecast(blender, shot, weights):
    """Hidden with the eye, Blender still evaluates the rig: its real past is read."""
    bpy = blender.bpy
    shot.hide_set(True)
    assert bpy.ops.contact_forecast.forecast(armature=shot.name) == {'FINISHED'}


def test_edit_mode(blender, shot):
    bpy = blender.bpy
    bpy.context.view_layer.objects.active = shot
    bpy.ops.object.mode_set(mode='EDIT')
    try:
        with pytest.raises(RuntimeError, match="is in Edit Mode"):
            bpy.ops.contact_forecast.forecast(armature=shot.name)
    finally:
        bpy.ops.object.mode_set(mode='OBJECT')


def test_constrained_bones(blender, shot):
    con = shot.pose.bones["left_elbow"].constraints.new('COPY_ROTATION')
    con.target = shot
    assert_refused(blender.bpy, "'left_elbow' .* Copy Rotation constraint", armature=shot.name)


def test_bones_set_by_drivers(blender, shot):
    fc = shot.driver_add('pose.bones["left_knee"].rotation_quaternion', 1)
    fc.driver.expression = "0.2"
    assert_refused(blender.bpy, r'pose.bones\["left_knee"\].rotation_quaternion\[1\] is set by a driver',
                   armature=shot.name)


def test_a_joint_map_file_not_chosen(blender, shot):
    blender.bpy.context.scene.contact_forecast.joint_map = 'FILE'
    assert_refused(blender.bpy, "Choose the joint map file", armature=shot.name)


def test_corrupt_and_missing_weights(blender, shot, tmp_path):
    bpy = blender.bpy
    bad = tmp_path / "motion.safetensors"
    bad.write_bytes(b"\x10\x00\x00\x00\x00\x00\x00\x00garbage!")
    assert_refused(bpy, "The forecast weights cannot be used: checkpoint .*motion.safetensors",
                   armature=shot.name, motion_weights=str(bad))
    assert_refused(bpy, "no such file", armature=shot.name, motion_weights=str(tmp_path / "none.safetensors"))
    pickle = tmp_path / "old.pt"
    pickle.write_bytes(b"PK\x03\x04 a torch.save file")
    assert_refused(bpy, "pickle or torch.save file", armature=shot.name, motion_weights=str(pickle))


def test_nothing_to_clear_or_apply(blender, shot):
    bpy = blender.bpy
    with pytest.raises(RuntimeError, match="shows no forecast: there is nothing to clear"):
        bpy.ops.contact_forecast.clear(armature=shot.name)
    with pytest.raises(RuntimeError, match="shows no forecast: there is nothing to apply"):
        bpy.ops.contact_forecast.apply(armature=shot.name)


def test_with_no_weights_files_chosen_the_shipped_weights_forecast(blender, shot):
    bpy = blender.bpy
    prefs = bpy.context.preferences.addons[blender.module].preferences
    saved = prefs.contact_weights, prefs.motion_weights
    prefs.contact_weights = prefs.motion_weights = ""
    api = blender.submodule("contact_forecast_addon.api")
    try:
        info = api.checkpoint_info(bpy.context)
        assert info["num_points"] == 2048 and info["past"] == 30 and info["future"] == 60
        result = api.forecast(bpy.context, shot)
        assert result.contact_maps.shape == (60, 22, 2048) and np.isfinite(result.joints).all()
        api.clear(bpy.context, shot)
    finally:
        prefs.contact_weights, prefs.motion_weights = saved


def test_without_torch_the_addon_forecasts_on_its_numpy_engine_and_a_gpu_says_what_to_do(extension_zip):
    """The zip is all a user needs: no PyTorch, the shipped weights, press Forecast."""
    result = run_in_blender(f"""
import importlib
import sys
sys.modules["torch"] = None          # this Blender's Python has no PyTorch
import blender_scenes as bs
bpy.ops.extensions.package_install_files(filepath={str(extension_zip)!r}, repo="user_default",
                                         enable_on_install=True)
module = "bl_ext.user_default.contact_forecast"
result["enabled"] = module in bpy.context.preferences.addons
result["panel"] = bpy.types.VIEW3D_PT_contact_forecast.is_registered
status = importlib.import_module(module + ".contact_forecast_addon.environment.torch_status")
result["status"] = status.torch_status()
rig = bs.walk_scene(bpy)
before = len(bpy.data.actions)
result["forecast"] = bpy.ops.contact_forecast.forecast(armature=rig.name) == {{'FINISHED'}}
result["new_actions"] = len(bpy.data.actions) - before          # the forecast's own, its empties'
result["torch_imported"] = sys.modules.get("torch") is not None
bpy.context.preferences.addons[module].preferences.device = 'CUDA'
try:
    bpy.ops.contact_forecast.forecast(armature=rig.name)
except RuntimeError as e:
    result["error"] = str(e)
""")
    assert result["enabled"] and result["panel"]
    assert result["status"] == "Forecast engine: numpy (built in); PyTorch not installed (optional, for a GPU)"
    assert result["forecast"] and result["new_actions"] > 0 and not result["torch_imported"]
    assert "The CUDA device was chosen, but PyTorch is not installed in Blender's Python" in result["error"]
    assert "choose Backend Auto" in result["error"] and "Install PyTorch" in result["error"]


@pytest.mark.parametrize("change, message", [({"blend_frames": -5}, r"Blend Frames must be from 0 to 60 \(got -5\)"),
                                             ({"contact_distance": float("nan")},
                                              r"Contact Distance must be a finite number \(got nan\)")])
def test_settings_out_of_range_are_refused_by_the_api(blender, shot, change, message):
    """Before: the API took blend_frames = -5, and contact_distance = nan gave 0 contacts without a word."""
    api = blender.api
    before = state(blender.bpy)
    with pytest.raises(api.ForecastError, match=message):
        api.forecast(blender.bpy.context, shot, settings=api.ForecastSettings(**change))
    assert state(blender.bpy) == before


def test_a_padded_past_is_not_called_stepped_and_keys_past_the_end_are_reported(blender, shot):
    """Before: a forecast at frame 15 also warned "looks stepped"; keys past the scene's end, nothing."""
    bpy, api = blender.bpy, blender.api
    bpy.context.scene.frame_end = 40
    bpy.context.scene.frame_set(15)
    result = api.forecast(bpy.context, shot)
    assert any("padded" in w for w in result.warnings)
    assert not any("stepped" in w for w in result.warnings)
    assert any("run to frame 75, past the scene's end frame (40)" in w for w in result.warnings)
