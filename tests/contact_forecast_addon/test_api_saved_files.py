"""A .blend saved by Contact Forecast 0.1.0 with a forecast shown (tests/fixtures/forecast_0.1.0.blend:
the test walk at 30 fps, forecast at frame 60 with the shipped weights, 30 frames keyed; saved by
Blender 4.2, the oldest supported, so that every supported Blender reads it) still Clears and Applies
with this version."""
from __future__ import annotations

import shutil

import numpy as np

import blender_scenes as bs
from blender_env import REPO_ROOT

FIXTURE = REPO_ROOT / "tests" / "fixtures" / "forecast_0.1.0.blend"


def open_fixture(bpy, tmp_path):
    path = tmp_path / FIXTURE.name          # a copy: the fixture itself is never saved over
    shutil.copy(FIXTURE, path)
    bpy.ops.wm.open_mainfile(filepath=str(path))
    return bpy.data.objects["Hero"]


def test_a_forecast_saved_by_0_1_0_clears(blender, tmp_path):
    bpy = blender.bpy
    rig = open_fixture(bpy, tmp_path)
    assert rig.animation_data.action.name == "HeroAction [forecast]"
    assert {o.name for o in bpy.data.objects} >= {"Hero contact map", "Hero contact left_foot"}

    assert bpy.ops.contact_forecast.clear(armature="Hero") == {'FINISHED'}

    user = bpy.data.actions["HeroAction"]
    assert rig.animation_data.action == user and not user.use_fake_user
    assert [a.name for a in bpy.data.actions] == ["HeroAction"]
    assert sorted(o.name for o in bpy.data.objects) == ["Floor", "Hero"]
    assert "contact_forecast" not in rig.keys()


def test_a_forecast_saved_by_0_1_0_applies(blender, tmp_path):
    bpy = blender.bpy
    rig = open_fixture(bpy, tmp_path)
    frames = [61.0, 75.0, 90.0]
    shown = np.array([bs.evaluated_heads(bpy, rig, f) for f in frames])
    past = np.array([bs.evaluated_heads(bpy, rig, f) for f in (20.0, 59.5, 60.0)])

    assert bpy.ops.contact_forecast.apply(armature="Hero", key_step=1) == {'FINISHED'}

    user = bpy.data.actions["HeroAction"]
    assert rig.animation_data.action == user and [a.name for a in bpy.data.actions] == ["HeroAction"]
    applied = np.array([bs.evaluated_heads(bpy, rig, f) for f in frames])
    assert np.abs(applied - shown).max() < 1e-4
    assert np.abs(np.array([bs.evaluated_heads(bpy, rig, f) for f in (20.0, 59.5, 60.0)]) - past).max() < 1e-5
    pelvis = [fc for fc in bs.all_fcurves(bpy, user) if fc.data_path == 'pose.bones["pelvis"].rotation_quaternion']
    keyed = {kp.co[0] for kp in pelvis[0].keyframe_points}
    assert set(range(61, 91)) <= keyed
