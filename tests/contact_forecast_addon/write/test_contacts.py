"""What a forecast shows besides the rig (write/contacts.py): empties and preview made on request, owned
by the forecast, removed by Clear and undo, replaced by the next forecast, never sampled as scene."""
from __future__ import annotations

import pytest

from blender_env import RecordingLayout
from contact_visuals import PREFIX, forecast, ids


def test_the_panel_offers_the_visuals_and_its_choices_reach_the_forecast(blender, walk):
    from types import SimpleNamespace

    bpy = blender.bpy
    panel = bpy.context.scene.contact_forecast
    drawn = SimpleNamespace(layout=RecordingLayout())
    bpy.types.VIEW3D_PT_contact_forecast.draw(drawn, bpy.context)
    assert {"prop contact_empties", "prop contact_preview", "prop preview_joint"} <= set(drawn.layout.lines)
    panel.preview_joint, panel.contact_empties = "right_foot", False

    assert bpy.ops.contact_forecast.forecast(armature="Hero") == {'FINISHED'}

    assert bpy.data.objects["Hero contact map"]["contact_forecast_shows"] == "right_foot"
    assert not [ob for ob in bpy.data.objects if ob.type == 'EMPTY']
    assert "preview" in panel.last_timings

def test_clear_removes_everything_the_forecast_made_and_the_users_meshes_are_untouched(blender, walk):
    bpy = blender.bpy
    floor = bpy.data.meshes["Floor"]
    before_floor = (sorted(floor.attributes.keys()), [tuple(v.co) for v in floor.vertices])
    before = ids(bpy)
    result = forecast(blender, walk)
    during = ids(bpy)
    assert result.contact_empties and result.preview
    assert len(during["node_groups"]) == 1 and len(during["materials"]) == 10
    assert len(during["collections"]) == 1 and len(during["objects"]) > len(before["objects"]) + 1
    assert (sorted(floor.attributes.keys()), [tuple(v.co) for v in floor.vertices]) == before_floor
    assert {"contact_empties", "preview"} <= set(result.timings)

    assert bpy.ops.contact_forecast.clear(armature="Hero") == {'FINISHED'}

    assert ids(bpy) == before
    assert (sorted(floor.attributes.keys()), [tuple(v.co) for v in floor.vertices]) == before_floor

def test_a_second_forecast_replaces_the_first_ones_empties_and_preview(blender, walk):
    bpy = blender.bpy
    forecast(blender, walk)
    result = forecast(blender, walk, frame=50)
    assert [c.name for c in bpy.data.collections] == ["Hero [forecast]"]
    assert len(bpy.data.node_groups) == 1 and len(bpy.data.materials) == 10
    assert sorted(a.name for a in bpy.data.objects[result.preview].data.attributes
                  if a.name.startswith(PREFIX))[0] == f"{PREFIX}100"

def test_the_preview_is_never_sampled_as_scene(blender, walk):
    bpy = blender.bpy
    sampling = blender.submodule("contact_forecast_addon.read.scene_points")
    forecast(blender, walk)
    sample = sampling.sample_scene(bpy.context, walk, (0, 0, 0), 2.5, 64)
    assert sample.objects == ["Floor"]

def test_clear_after_save_and_reopen_removes_everything(blender, walk, tmp_path):
    bpy = blender.bpy
    before = ids(bpy)
    forecast(blender, walk)
    path = str(tmp_path / "shot.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    assert "Hero contact map" in bpy.data.objects and "Hero [forecast]" in bpy.data.collections

    assert bpy.ops.contact_forecast.clear(armature="Hero") == {'FINISHED'}

    assert ids(bpy) == before

def test_clear_copes_with_parts_deleted_by_hand_and_keeps_what_the_user_put_in_the_collection(blender, walk):
    bpy = blender.bpy
    result = forecast(blender, walk)
    bpy.data.objects.remove(bpy.data.objects[result.contact_empties[0]])
    mine = bpy.data.objects.new("Mine", None)
    bpy.data.collections["Hero [forecast]"].objects.link(mine)

    blender.api.clear(bpy.context, walk)

    assert "Hero [forecast]" not in bpy.data.collections and "Hero contact map" not in bpy.data.objects
    assert mine.name in bpy.context.scene.collection.objects
    assert not bpy.data.node_groups and not bpy.data.materials

def test_undo_of_a_forecast_leaves_nothing(blender, walk):
    bpy = blender.bpy
    before = ids(bpy)
    bpy.ops.ed.undo_push(message="before the forecast")
    assert bpy.ops.contact_forecast.forecast('EXEC_DEFAULT', True, armature="Hero",
                                             contact_distance=0.6) == {'FINISHED'}
    assert "Hero contact map" in bpy.data.objects

    bpy.ops.ed.undo()

    assert ids(bpy) == before

def test_switched_off_there_are_no_empties_and_no_preview(blender, walk):
    bpy = blender.bpy
    before = ids(bpy)
    result = forecast(blender, walk, contact_empties=False, contact_preview=False)
    assert result.contact_empties == [] and result.preview == ""
    after = ids(bpy)
    assert after["objects"] == before["objects"] and after["collections"] == before["collections"]
    assert after["node_groups"] == [] and after["materials"] == []

def test_an_unknown_preview_joint_is_refused_before_anything_changes(blender, walk):
    bpy = blender.bpy
    before = ids(bpy)
    with pytest.raises(RuntimeError, match="no joint 'left_toe' to preview"):
        bpy.ops.contact_forecast.forecast(armature="Hero", preview_joint="left_toe")
    assert ids(bpy) == before and "contact_forecast" not in walk.keys()
