"""What a forecast shows besides the keyed rig, on the installed add-on: contact-point empties and the
contact-map preview (its colours follow the frame through Geometry Nodes, so it renders in a Blender
without the add-on), all of it removed by Clear, after save and reopen too, and by undo."""
from __future__ import annotations

import json

import numpy as np
import pytest

import blender_scenes as bs
import forecast_rigs
from blender_env import RecordingLayout, run_in_blender

J = forecast_rigs.JOINTS.index
PREFIX = "contact_map_"
IDS = ("actions", "objects", "meshes", "collections", "node_groups", "materials")


def api(blender):
    return blender.submodule("contact_forecast_addon.api")


def preview_module(blender):
    return blender.submodule("contact_forecast_addon.write.preview")


def ids(bpy) -> dict:
    return {name: sorted(x.name for x in getattr(bpy.data, name)) for name in IDS}


def forecast(blender, rig, frame=None, **settings):
    """A forecast with a contact distance generous enough that the random weights find contacts."""
    a = api(blender)
    settings.setdefault("contact_distance", 0.6)
    return a.forecast(blender.bpy.context, rig, frame, settings=a.ForecastSettings(**settings))


def evaluated_preview(bpy, preview) -> dict:
    """The preview as evaluated for the current frame (through the depsgraph): per scene point its
    contact value and colour, gathered from the point clouds its Geometry Nodes make."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    parts = {"scene_point": [], "contact": [], "contact_color": [], "position": []}
    for inst in depsgraph.object_instances:
        if inst.object.type != 'POINTCLOUD' or inst.parent is None or inst.parent.original != preview:
            continue
        attrs = inst.object.data.attributes
        n = len(attrs["position"].data)
        for name, prop, width, dtype in (("scene_point", "value", 1, np.int32), ("contact", "value", 1, np.float32),
                                         ("contact_color", "color", 4, np.float32),
                                         ("position", "vector", 3, np.float32)):
            buf = np.empty(n * width, dtype)
            attrs[name].data.foreach_get(prop, buf)
            parts[name].append(buf.reshape(n, width) if width > 1 else buf)
    out = {k: np.concatenate(v) if v else np.zeros(0) for k, v in parts.items()}
    order = np.argsort(out["scene_point"])
    return {k: v[order] for k, v in out.items()}


# -- contact-point empties -------------------------------------------------------------------------------------

def assert_empties_show_the_contacts(bpy, result, contacts):
    """One empty per joint in contact on some frame; on every keyed frame it sits on its contact point,
    a sampled scene point, while the joint is in contact, and is shrunk to nothing while it is not."""
    touching = np.flatnonzero((contacts[..., 3] > 0.5).any(axis=0))
    assert len(touching) > 0, "the forecast should find contacts for this test to mean anything"
    names = {f"Hero contact {forecast_rigs.JOINTS[j]}": j for j in touching}
    assert sorted(result.contact_empties) == sorted(names)
    collection = bpy.data.collections["Hero [forecast]"]
    assert {ob.name for ob in collection.objects if ob.type == 'EMPTY'} == set(names)
    shown = hidden = 0
    for k, frame in enumerate(result.frames):
        bpy.context.scene.frame_set(int(frame))
        for name, j in names.items():
            empty = bpy.data.objects[name]
            location, scale = np.array(empty.matrix_world.translation), np.array(empty.scale)
            if contacts[k, j, 3] > 0.5:
                assert np.allclose(scale, 1.0) and empty["contact"] == 1.0
                assert np.abs(location - contacts[k, j, :3]).max() < 1e-4
                assert np.linalg.norm(result.scene_points - location, axis=1).min() < 1e-4
                shown += 1
            else:
                assert np.all(scale == 0.0) and empty["contact"] == 0.0
                hidden += 1
    assert shown == int((contacts[:, touching, 3] > 0.5).sum())
    return shown, hidden


def test_the_forecasts_empties_sit_on_its_sampled_scene_points(blender, walk):
    bpy = blender.bpy
    result = forecast(blender, walk)
    assert len(result.frames) == len(result.contact_points)          # scene and model both at 30 fps
    shown, _ = assert_empties_show_the_contacts(bpy, result, result.contact_points)
    assert shown > 0


def contact_pattern(points: np.ndarray) -> np.ndarray:
    """Contact points [30, 22, 4] on given scene points: the left foot touches on frames 0-9 and 20-29
    (moving from point to point), the right wrist on frames 5-14, no other joint ever."""
    cp = np.zeros((30, 22, 4))
    for k in list(range(10)) + list(range(20, 30)):
        cp[k, J("left_foot")] = [*points[k], 1.0]
    for k in range(5, 15):
        cp[k, J("right_wrist")] = [*points[40 + k], 1.0]
    return cp


def keyed_contacts(blender, rig, points, contacts, **settings):
    bpy = blender.bpy
    a = api(blender)
    joints = bs.evaluated_heads(bpy, rig, 60)[None].repeat(len(contacts), 0)
    maps = np.zeros((len(contacts), 22, len(points)), np.float32)
    return a.key_prediction(bpy.context, rig, joints, contacts, contact_maps=maps, scene_points=points,
                            settings=a.ForecastSettings(contact_cleanup=False, **settings))


def test_an_empty_is_hidden_exactly_on_the_frames_its_joint_is_not_in_contact(blender, walk):
    bpy = blender.bpy
    points = np.random.default_rng(1).uniform(-1, 1, (64, 3))
    contacts = contact_pattern(points)
    result = keyed_contacts(blender, walk, points, contacts)
    shown, hidden = assert_empties_show_the_contacts(bpy, result, contacts)
    assert (shown, hidden) == (30, 30)


def test_empties_are_hidden_outside_the_forecast_and_keyed_with_constant_interpolation(blender, walk):
    bpy = blender.bpy
    points = np.random.default_rng(1).uniform(-1, 1, (64, 3))
    contacts = contact_pattern(points)
    result = keyed_contacts(blender, walk, points, contacts)
    empties = [bpy.data.objects[n] for n in result.contact_empties]
    for empty in empties:
        curves = bs.all_fcurves(bpy, empty.animation_data.action)
        assert {fc.data_path for fc in curves} == {"location", "scale", '["contact"]'}
        for fc in curves:
            assert {kp.interpolation for kp in fc.keyframe_points} == {'CONSTANT'}
    assert [61, 90] == [int(result.frames[0]), int(result.frames[-1])]
    for frame in (60, 91):
        bpy.context.scene.frame_set(frame)
        assert all(tuple(e.scale) == (0, 0, 0) for e in empties)
    foot = bpy.data.objects["Hero contact left_foot"]
    # between two keys an empty stays where it was, and while out of contact it holds its last point
    bpy.context.scene.frame_set(64, subframe=0.5)
    assert np.abs(np.array(foot.location) - points[3]).max() < 1e-6 and foot.scale[0] == 1.0
    bpy.context.scene.frame_set(75)
    assert np.abs(np.array(foot.location) - points[9]).max() < 1e-6 and foot.scale[0] == 0.0


# -- the contact-map preview -----------------------------------------------------------------------------------

def test_the_preview_colours_follow_the_frame_and_match_the_contact_maps(blender, walk):
    bpy = blender.bpy
    cp = preview_module(blender)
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


def test_the_preview_can_show_one_joints_contact_map(blender, walk):
    bpy = blender.bpy
    assert bpy.ops.contact_forecast.forecast(armature="Hero", preview_joint="left_foot",
                                             contact_distance=0.6) == {'FINISHED'}
    preview = bpy.data.objects["Hero contact map"]
    assert preview["contact_forecast_shows"] == "left_foot"
    result = api(blender).forecast(bpy.context, walk, settings=api(blender).ForecastSettings(
        preview_joint="left_foot"))
    bpy.context.scene.frame_set(int(result.frames[10]))
    ev = evaluated_preview(bpy, bpy.data.objects[result.preview])
    assert np.abs(ev["contact"] - result.contact_maps[10, J("left_foot")]).max() < 1e-6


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


def test_the_ramp_of_the_geometry_nodes_is_the_documented_one(blender, blender_scene):
    """Known values through the real node tree: the colours are the ramp's, bin by bin."""
    bpy = blender.bpy
    cp = preview_module(blender)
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
    a = api(blender)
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

    api(blender).clear(bpy.context, walk)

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


def test_a_large_preview_is_quick(blender, walk):
    """5000 scene points × 60 frames: every frame stored in bulk, the node tree built once."""
    bpy = blender.bpy
    rng = np.random.default_rng(0)
    points = np.concatenate([rng.uniform(-2, 2, (5000, 2)), np.zeros((5000, 1))], -1)
    maps = rng.uniform(0, 1, (60, 22, 5000)).astype(np.float32)
    joints = bs.evaluated_heads(bpy, walk, 60)[None].repeat(60, 0)
    result = api(blender).key_prediction(bpy.context, walk, joints, contact_maps=maps, scene_points=points)
    print(json.dumps({k: round(v * 1000, 1) for k, v in result.timings.items()}))
    assert result.timings["preview"] < 1.0
    bpy.context.scene.frame_set(75)
    ev = evaluated_preview(bpy, bpy.data.objects[result.preview])
    assert np.abs(ev["contact"] - maps[14].max(axis=0)).max() < 1e-6
