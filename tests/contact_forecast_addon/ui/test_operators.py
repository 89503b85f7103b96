"""The operators (ui/operators.py): a property given to an operator wins over the panel's value."""
from __future__ import annotations


def test_operator_properties_override_the_panel(blender, walk):
    bpy = blender.bpy
    panel = bpy.context.scene.contact_forecast
    panel.frames = 45
    assert bpy.ops.contact_forecast.forecast(armature=walk.name, frames=12, contact_cleanup=False) == {'FINISHED'}
    assert walk["contact_forecast"]["end"] == 72
    assert "frames 61-72 keyed" in panel.last_summary and "ms" in panel.last_timings
    bpy.ops.contact_forecast.forecast(armature=walk.name)
    assert walk["contact_forecast"]["end"] == 105
