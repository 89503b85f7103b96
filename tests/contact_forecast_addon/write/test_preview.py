"""The contact-map preview (write/preview.py): the colour ramp and frame values (numpy), and the preview
object whose Geometry Nodes pick the frame's contact values, in the viewport and in renders without
the add-on."""
from __future__ import annotations

import numpy as np

import blender_scenes as bs
import forecast_rigs
from addon_source import addon_module
from blender_env import run_in_blender
from contact_visuals import PREFIX, evaluated_preview, forecast

cp = addon_module("write.preview")

J = forecast_rigs.JOINTS.index


def test_the_ramp_runs_from_indigo_to_red_and_clamps():
    colours = cp.ramp_colours(np.array([-1.0, 0.0, 1.0, 2.0]))
    assert np.allclose(colours[0], colours[1]) and np.allclose(colours[2], colours[3])
    assert colours[1, 2] > colours[1, 0] > colours[1, 1]            # indigo: blue, then red
    assert colours[2, 0] > 10 * colours[2, 2]                        # red
    assert np.all(colours[:, 3] == 1.0)

def test_the_ramp_is_linear_between_its_stops_in_linear_rgb():
    mid = cp.ramp_colours(np.array([0.125]))[0, :3]
    assert np.allclose(mid, (cp.RAMP_LINEAR[0] + cp.RAMP_LINEAR[1]) / 2)
    # sRGB 0.5 is linear 0.214
    assert abs(cp.srgb_to_linear(0.5) - 0.21404) < 1e-4

def test_the_ramp_tells_low_from_high_contact_by_brightness():
    """Readable without hue: perceived luminance rises from no contact to the middle of the ramp."""
    luminance = cp.ramp_colours(np.linspace(0, 0.6, 7))[:, :3] @ np.array([0.2126, 0.7152, 0.0722])
    assert np.all(np.diff(luminance) > 0)

def test_colour_steps_cover_zero_to_one_in_equal_bins():
    v = np.array([-0.5, 0.0, 0.0999, 0.1, 0.55, 0.9, 0.95, 1.0, 3.0], np.float32)
    assert cp.value_bins(v).tolist() == [0, 0, 0, 1, 5, 9, 9, 9, 9]

def test_frame_values_take_the_largest_joint_or_the_chosen_one():
    maps = np.zeros((3, 22, 2), np.float32)
    maps[:, 10, 0] = [0.1, 0.2, 0.3]
    maps[:, 4, 0] = [0.5, 0.0, 0.0]
    assert cp.frame_values(maps, None, 30, 30, 3)[:, 0].tolist() == [0.5, np.float32(0.2), np.float32(0.3)]
    assert cp.frame_values(maps, 10, 30, 30, 3)[:, 0].tolist() == [np.float32(0.1), np.float32(0.2),
                                                                   np.float32(0.3)]

def test_frame_values_at_another_scene_rate_take_the_nearest_model_frame():
    maps = np.arange(60, dtype=np.float32)[:, None, None] * np.ones((1, 22, 1), np.float32)
    at_24 = cp.frame_values(maps, None, 30, 24, 48)[:, 0]
    # scene frame 1 at 24 fps is 1.25 model frames: model frame 1 (index 0); frame 48 is model frame 60
    assert at_24[0] == 0 and at_24[-1] == 59 and len(at_24) == 48
    assert np.all(np.diff(at_24) >= 1)

def test_attribute_names_carry_the_scene_frame():
    assert cp.attribute_name(61) == "contact_map_61" and cp.attribute_name(-3.0) == "contact_map_-3"

def test_the_preview_colours_follow_the_frame_and_match_the_contact_maps(blender, walk):
    bpy = blender.bpy
    cp = blender.submodule("contact_forecast_addon.write.preview")
    result = forecast(blender, walk)
    preview = bpy.data.objects[result.preview]
    assert preview.name == "Hero contact map" and preview.users_collection[0].name == "Hero [forecast]"
    # every forecast frame is stored in the preview's own mesh
    assert sorted(a.name for a in preview.data.attributes if a.name.startswith(PREFIX)) == \
        sorted(f"{PREFIX}{int(f)}" for f in result.frames)
    shown = result.contact_maps.max(axis=1)                              # [T, N]: the largest over joints
    seen = []
    for k in (0, 29, 59):
        bpy.context.scene.frame_set(int(result.frames[k]))
        ev = evaluated_preview(bpy, preview)
        assert list(ev["scene_point"]) == list(range(len(result.scene_points)))
        assert np.abs(ev["position"] - result.scene_points).max() < 1e-5
        assert np.abs(ev["contact"] - shown[k]).max() < 1e-6
        assert np.abs(ev["contact_color"] - cp.ramp_colours(shown[k])).max() < 2e-3
        seen.append(ev["contact_color"])
    assert np.abs(seen[0] - seen[2]).max() > 1e-3          # the colours change with the frame
    # before the forecast the preview holds its first frame, after it its last
    bpy.context.scene.frame_set(int(result.frames[-1]) + 20)
    assert np.abs(evaluated_preview(bpy, preview)["contact"] - shown[-1]).max() < 1e-6
    # the node group is laid out left to right to be read in the node editor, as are the materials
    group = preview.modifiers["Contact Map"].node_group
    places = [tuple(node.location) for node in group.nodes]
    assert len(set(places)) == len(places)
    assert places[0] == (-600, 300) and tuple(group.nodes["Group Output"].location) == (2420, 0)
    material = bpy.data.materials[f"{preview.name} 0.0-0.1"]
    assert sorted(node.location.x for node in material.node_tree.nodes) == [-400, -180, 40]

def test_the_preview_can_show_one_joints_contact_map(blender, walk):
    bpy = blender.bpy
    assert bpy.ops.contact_forecast.forecast(armature="Hero", preview_joint="left_foot",
                                             contact_distance=0.6) == {'FINISHED'}
    preview = bpy.data.objects["Hero contact map"]
    assert preview["contact_forecast_shows"] == "left_foot"
    result = blender.api.forecast(bpy.context, walk, settings=blender.api.ForecastSettings(
        preview_joint="left_foot"))
    bpy.context.scene.frame_set(int(result.frames[10]))
    ev = evaluated_preview(bpy, bpy.data.objects[result.preview])
    assert np.abs(ev["contact"] - result.contact_maps[10, J("left_foot")]).max() < 1e-6

def test_the_ramp_of_the_geometry_nodes_is_the_documented_one(blender, blender_scene):
    """Known values through the real node tree: the colours are the ramp's, bin by bin."""
    bpy = blender.bpy
    cp = blender.submodule("contact_forecast_addon.write.preview")
    values = np.linspace(-0.2, 1.2, 29, dtype=np.float32)
    points = np.stack([np.arange(29.0), np.zeros(29), np.zeros(29)], -1)
    coll = bpy.data.collections.new("C")
    bpy.context.scene.collection.children.link(coll)
    rig = bpy.data.objects.new("R", None)
    made = cp.create_contact_preview(rig, coll, points, np.array([5, 6]), np.stack([values, values[::-1]]),
                                     radius=0.1, label="test")
    preview = made[0]
    bpy.context.scene.frame_set(5)
    ev = evaluated_preview(bpy, preview)
    assert np.abs(ev["contact"] - values).max() < 1e-7
    assert np.abs(ev["contact_color"] - cp.ramp_colours(values)).max() < 2e-3
    # every point cloud has the material of its colour step
    depsgraph = bpy.context.evaluated_depsgraph_get()
    for inst in depsgraph.object_instances:
        if inst.object.type == 'POINTCLOUD' and inst.parent is not None and inst.parent.original == preview:
            data = inst.object.data
            v = np.empty(len(data.attributes["contact"].data), np.float32)
            data.attributes["contact"].data.foreach_get("value", v)
            steps = set(cp.value_bins(v).tolist())
            assert len(steps) == 1 and data.materials[0].original == made[3 + steps.pop()]
    bpy.context.scene.frame_set(6)
    assert np.abs(evaluated_preview(bpy, preview)["contact"] - values[::-1]).max() < 1e-7

RENDER = r"""
import sys
import numpy as np
bpy.ops.wm.open_mainfile(filepath=PATH)
scene = bpy.context.scene
result["addon"] = [m for m in sys.modules if "contact_forecast" in m]
result["handlers"] = len(bpy.app.handlers.frame_change_pre) + len(bpy.app.handlers.frame_change_post)
for ob in scene.objects:
    ob.hide_render = ob.name != "Hero contact map"
cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
scene.collection.objects.link(cam)
cam.data.type, cam.data.ortho_scale = 'ORTHO', 3.0
cam.location = (0.0, 0.0, 5.0)
scene.camera = cam
scene.render.resolution_x = scene.render.resolution_y = 40
scene.render.resolution_percentage = 100
scene.cycles.device, scene.cycles.samples = 'CPU', 2
scene.cycles.use_denoising = False
for engine in ("BLENDER_WORKBENCH", "CYCLES"):
    scene.render.engine = engine
    for frame in FRAMES:
        scene.frame_set(frame)
        scene.render.filepath = f"{OUT}/{engine}_{frame}.png"
        bpy.ops.render.render(write_still=True)
        image = bpy.data.images.load(scene.render.filepath)
        px = np.array(image.pixels[:], np.float32).reshape(-1, 4)[:, :3]
        result[f"{engine}_{frame}"] = px.tolist()
"""

def test_a_preview_frame_renders_in_workbench_and_cycles_without_the_addon(blender, walk, tmp_path):
    """Saved, then opened in a Blender with no add-on installed: the preview renders, and two frames
    render differently (a contact blob sweeps across a grid of points)."""
    bpy = blender.bpy
    a = blender.api
    grid = np.stack(np.meshgrid(np.linspace(-1.2, 1.2, 25), np.linspace(-1.2, 1.2, 25)), -1).reshape(-1, 2)
    points = np.concatenate([grid, np.zeros((len(grid), 1))], -1)
    t = np.arange(1, 31)
    centre = np.stack([np.linspace(-1.0, 1.0, 30), np.zeros(30)], -1)
    blob = np.exp(-((grid[None] - centre[:, None]) ** 2).sum(-1) / (2 * 0.3 ** 2))      # [T, N]
    maps = np.repeat(blob[:, None], 22, axis=1)
    joints = bs.evaluated_heads(bpy, walk, 60)[None] + 0.01 * t[:, None, None]
    result = a.key_prediction(bpy.context, walk, joints, contact_maps=maps, scene_points=points)
    assert result.preview == "Hero contact map"
    path = tmp_path / "preview.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    frames = (61, 90)

    out = run_in_blender(f"PATH = {str(path)!r}\nOUT = {str(tmp_path)!r}\nFRAMES = {frames!r}\n" + RENDER)

    assert out["addon"] == [] and out["handlers"] == 0
    for engine in ("BLENDER_WORKBENCH", "CYCLES"):
        a_px, b_px = (np.array(out[f"{engine}_{f}"]) for f in frames)
        for px in (a_px, b_px):
            background = np.median(px[:40], axis=0)           # the top row: the world, no points there
            drawn = np.abs(px - background).max(axis=1) > 0.05
            assert drawn.mean() > 0.05, engine        # not blank
        assert np.abs(a_px - b_px).max(axis=1).mean() > 0.01, engine     # the frames differ
        # the hot end of the ramp is where the blob is: red-dominant pixels on the left first, then right
        hot = [(px[:, 0] > px[:, 1] + 0.1) & (px[:, 0] > px[:, 2] + 0.1) for px in (a_px, b_px)]
        cols = np.tile(np.arange(40), 40)
        assert hot[0].any() and hot[1].any(), engine
        assert cols[hot[0]].mean() < 20 < cols[hot[1]].mean(), engine


# -- ownership: Clear, save and reopen, undo -------------------------------------------------------------------

def test_a_large_preview_stores_every_frame(blender, walk):
    """5000 scene points × 60 frames: every frame stored in bulk, the node tree built once."""
    bpy = blender.bpy
    rng = np.random.default_rng(0)
    points = np.concatenate([rng.uniform(-2, 2, (5000, 2)), np.zeros((5000, 1))], -1)
    maps = rng.uniform(0, 1, (60, 22, 5000)).astype(np.float32)
    joints = bs.evaluated_heads(bpy, walk, 60)[None].repeat(60, 0)
    result = blender.api.key_prediction(bpy.context, walk, joints, contact_maps=maps, scene_points=points)
    mesh = bpy.data.objects[result.preview].data
    assert sum(name.startswith(PREFIX) for name in mesh.attributes.keys()) == 60     # (its speed: make bench)
    bpy.context.scene.frame_set(75)
    ev = evaluated_preview(bpy, bpy.data.objects[result.preview])
    assert np.abs(ev["contact"] - maps[14].max(axis=0)).max() < 1e-6


def test_reading_the_past_and_computing_paths_leave_the_previews_unevaluated(blender, walk):
    """A preview rebuilds on every frame evaluated; a forecast evaluates dozens (its past, its motion
    paths), so it holds every preview still while it does, and gives them back as they were."""
    bpy = blender.bpy
    cp = blender.submodule("contact_forecast_addon.write.preview")
    forecast(blender, walk)
    other = cp.create_contact_preview(bpy.data.objects.new("R", None), bpy.context.scene.collection,
                                      np.zeros((3, 3)), np.array([5, 6]), np.zeros((2, 3)), 0.1, "test")[0]
    other.modifiers["Contact Map"].show_viewport = False       # a second preview, its modifier turned off
    shown_at = []                                               # per frame evaluated: previews whose nodes run

    def look(scene, depsgraph):
        shown_at.append([o.name for o in bpy.data.objects if "contact_forecast_shows" in o
                         and o.modifiers["Contact Map"].show_viewport])
    bpy.app.handlers.frame_change_post.append(look)
    try:
        again = forecast(blender, walk, motion_paths=True)
    finally:
        bpy.app.handlers.frame_change_post.remove(look)
    assert "motion_paths" in again.timings
    assert len(shown_at) > 60 and not any(shown_at[:-1])       # the past's frames and the paths' frames
    assert bpy.data.objects[again.preview].modifiers["Contact Map"].show_viewport
    assert not other.modifiers["Contact Map"].show_viewport
    shown = again.contact_maps.max(axis=1)
    bpy.context.scene.frame_set(int(again.frames[5]))
    assert np.abs(evaluated_preview(bpy, bpy.data.objects[again.preview])["contact"] - shown[5]).max() < 1e-6
