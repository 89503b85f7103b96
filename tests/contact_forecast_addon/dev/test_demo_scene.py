"""The demo scene (contact_forecast_addon/dev/demo_scene.py) in the real bpy module, keyed through the
installed extension's API: the room is built from the world's boxes, and the walk keyed on the
skinned rig reproduces the world's joints."""
import importlib

import numpy as np
import pytest

from contact_forecast_addon.dev import demo_scene
from model.world.demo_world import demo_world


@pytest.fixture
def built(blender, blender_scene):
    api = importlib.import_module("contact_forecast")        # the installed extension's API
    world = demo_world(0)
    return world, demo_scene.build_demo(blender.bpy, api, world)


def test_the_keyed_walk_reproduces_the_world_joints(blender, built):
    world, made = built
    bpy = blender.bpy
    f = world.forecast_frame
    frames = [2, 2 + f // 2, 2 + f]                     # model frame k is scene frame k + 2
    heads = demo_scene.evaluated_heads(bpy, made["rig"], frames)
    truth = world.joints[[0, f // 2, f]]
    assert np.abs(heads - truth).max() < 0.01
    assert bpy.context.scene.frame_current == 2 + f


def test_the_room_has_every_box_and_the_character_is_skinned(blender, built):
    world, made = built
    bpy = blender.bpy
    faces = sum(len(o.data.polygons) for k, o in made.items() if k in set(world.kinds))
    assert faces == 6 * len(world.boxes)
    body = next(o for o in bpy.data.objects if o.parent == made["rig"] and o.type == 'MESH')
    assert body.modifiers[0].type == 'ARMATURE' and body.modifiers[0].object == made["rig"]
    assert {g.name for g in body.vertex_groups} == {b.name for b in made["rig"].data.bones}
    assert made["ceiling"].hide_render and not made["ceiling"].hide_viewport
    assert bpy.context.scene.camera == made["camera"]


@pytest.fixture
def small_demo(blender, blender_scene, tmp_path):
    """The whole demo (forecast with the shipped weights, frames and filmstrip) at a small size."""
    api = importlib.import_module("contact_forecast")
    report = demo_scene.run_demo(blender.bpy, api, tmp_path, render_frames=(30,), resolution=(320, 180),
                                 panel_resolution=(320, 180))
    return report, tmp_path


def test_the_demo_pictures_show_the_red_contact_markers_and_the_filmstrip(small_demo):
    report, out = small_demo
    assert report["checks"]["ok"], report["checks"]["problems"]
    pixels = report["checks"]["pictures"]["marker_pixels"]
    assert pixels["forecast_30.png"] >= 4
    # every frame that shows contacts shows its markers (checks ok); how many panels show contacts is
    # the weights' forecast
    assert sum(pixels[f"filmstrip_panel_{k}.png"] >= 4 for k in range(1, 5)) >= 2
    assert pixels["filmstrip_panel_0.png"] == 0                 # the past: no forecast contacts yet
    assert report["checks"]["pictures"]["filmstrip_size"] == [5 * 320 + 4 * 4, 180]
    assert (out / "filmstrip.png").is_file()


def test_the_picture_check_fails_when_the_markers_are_not_drawn(blender, small_demo):
    bpy = blender.bpy
    report, out = small_demo
    for obj in bpy.data.objects:
        if obj.name.endswith(" marker"):
            obj.hide_render = True
    frame = report["forecast_frame"] + 30
    png = out / "no_markers.png"
    expected = demo_scene.pictures.render_frame(bpy, frame, png, "no markers")
    checks = demo_scene.pictures.picture_checks(bpy, {str(png): expected}, out / "filmstrip.png", (320, 180))
    assert expected > 0
    assert checks["marker_pixels"]["no_markers.png"] == 0
    assert checks["problems"] == [f"no_markers.png shows {expected} contact(s) but only 0 marker-red pixels "
                                  "(at least 4)"]
