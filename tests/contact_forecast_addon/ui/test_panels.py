"""The Forecast panel (ui/panels.py): the detected joint map, the settings with their resolved values,
the weights' values, the buttons and the last forecast's status."""
from __future__ import annotations

import blender_scenes as bs
from blender_env import RecordingLayout


def test_the_panel_names_the_detected_joint_map(blender, blender_scene):
    bpy = blender.bpy
    a = blender.api
    rig = bs.build_rig(bpy, names=bs.mixamo_names("mixamorig1:"))
    assert a.describe_joint_map(rig) == (True, "Mixamo: 22 joints mapped")
    ok, text = a.describe_joint_map(rig, "unreal")
    assert not ok and "no bone for pelvis ('pelvis')" in text


# -- what the forecast owns -----------------------------------------------------------------------------------

def test_the_panel_shows_settings_checkpoint_values_buttons_and_the_last_status(blender, walk):
    from types import SimpleNamespace

    bpy = blender.bpy
    bpy.ops.contact_forecast.forecast(armature=walk.name)
    panel = SimpleNamespace(layout=RecordingLayout())
    bpy.types.VIEW3D_PT_contact_forecast.draw(panel, bpy.context)
    lines = panel.layout.lines
    for expected in ("prop armature", "prop joint_map", "prop contact_distance", "prop frames",
                     "Past 30 · future 60 frames at 30 fps", "σ 0.2 m · radius 2.5 m · 256 points",
                     "contact_forecast.forecast", "contact_forecast.clear", "contact_forecast.apply",
                     "contact_forecast.forecast (Extend).extend=True", "prop extend_to",
                     "prop contact_forecast_live", "prop live_delay"):
        assert expected in lines
    assert any(line.startswith("Hero: frames 61-120 keyed") for line in lines)
    assert any("total" in line for line in lines)
