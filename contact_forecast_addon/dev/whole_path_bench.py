"""The speed of the whole path in Blender (bpy): a fixed scene of about a million triangles and the
demo's skinned character, timed step by step.

The scene is the demo's room and walk, plus a floor under it subdivided by a modifier and a
high-poly prop instanced from a collection around the character, so the sampling has to read
modifier-evaluated meshes and instances. `time_forecasts` times warm forecasts (median per step),
and `time_keying` bulk keying against per-key `keyframe_insert`; the cold forecast (engine import and
weight loading) is timed by dev/run.py in a fresh process on the saved file.

A developer tool that runs from the source tree (dev/ is not in the extension zip): `api` is the
installed extension's public API; the bulk keying helpers come from the installed package too.
"""
from __future__ import annotations

import importlib
import statistics
import time

import numpy as np

from model.world.demo_world import demo_world

from .demo_scene import build_demo

STEPS = ("read_past", "sample_scene", "contact_maps", "contact_net", "motion_net", "retarget",
         "contact_cleanup", "keying", "contact_empties", "preview", "total")


def ground_plane(bpy, centre, size: float, levels: int, collection):
    mesh = bpy.data.meshes.new("Bench ground")
    h = size / 2
    cx, cy, cz = centre
    mesh.from_pydata([(cx - h, cy - h, cz), (cx + h, cy - h, cz), (cx + h, cy + h, cz), (cx - h, cy + h, cz)],
                     [], [(0, 1, 2, 3)])
    obj = bpy.data.objects.new("Bench ground", mesh)
    collection.objects.link(obj)
    mod = obj.modifiers.new("Subdivision", 'SUBSURF')
    mod.subdivision_type = 'SIMPLE'
    mod.levels = mod.render_levels = levels
    return obj


def _prop_collection(bpy, subdivisions: int):
    import bmesh

    props = bpy.data.collections.new("Bench props")
    mesh = bpy.data.meshes.new("Bench prop")
    bm = bmesh.new()
    bmesh.ops.create_icosphere(bm, subdivisions=subdivisions, radius=0.25)
    bm.to_mesh(mesh)
    bm.free()
    props.objects.link(bpy.data.objects.new("Bench prop", mesh))
    return props


def installed_module(api, name: str):
    """A module of the installed add-on, next to its API: name "blender_data.keying" is
    bl_ext.<repository>.contact_forecast.contact_forecast_addon.blender_data.keying."""
    return importlib.import_module(f"{api.__name__.rsplit('.', 1)[0]}.{name}")


def build_bench_scene(bpy, api, seed: int = 0, ground_levels: int = 9, prop_subdivisions: int = 6,
                      instances: int = 24) -> dict:
    """The demo scene plus ~1M triangles near the character. Returns the demo's objects, the
    forecast frame and the evaluated triangle count."""
    world = demo_world(seed)
    made = build_demo(bpy, api, world)
    scene = bpy.context.scene
    extra = bpy.data.collections.new("Bench geometry")
    scene.collection.children.link(extra)
    root = world.joints[world.forecast_frame, 0]
    ground_plane(bpy, (root[0], root[1], -0.02), 12.0, ground_levels, extra)
    props = _prop_collection(bpy, prop_subdivisions)
    rng = np.random.default_rng(seed)
    for i in range(instances):
        empty = bpy.data.objects.new(f"Bench prop instance {i}", None)
        empty.instance_type = 'COLLECTION'
        empty.instance_collection = props
        a, r = rng.uniform(0, 2 * np.pi), rng.uniform(0.8, 2.4)
        empty.location = (root[0] + r * np.cos(a), root[1] + r * np.sin(a), root[2] + rng.uniform(0.5, 1.8))
        extra.objects.link(empty)
    return {**made, "frame": world.forecast_frame + 2, "triangles": evaluated_triangles(bpy)}


def evaluated_triangles(bpy) -> int:
    """Triangles of every visible evaluated mesh instance in the scene (modifiers and instances included)."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    total = 0
    counted = {}
    for inst in depsgraph.object_instances:
        obj = inst.object
        if obj.type != 'MESH':
            continue
        key = obj.data.name
        if key not in counted:
            mesh = obj.data
            mesh.calc_loop_triangles()
            counted[key] = len(mesh.loop_triangles)
        total += counted[key]
    return total


def time_forecasts(bpy, api, rig, frame: int, runs: int = 7) -> dict:
    """Median seconds per step over `runs` warm forecasts (after one that loads the model).
    Contact cleanup is the retargeting time with cleanup on minus off."""
    settings = api.ForecastSettings()
    api.forecast(bpy.context, rig, frame=frame, settings=settings)          # warm-up: loads the model
    samples = {k: [] for k in STEPS}
    for cleanup in (True, False):
        for k in range(runs):
            settings.contact_cleanup = cleanup
            t0 = time.perf_counter()       # frames one apart in turn: each forecast samples the scene
            result = api.forecast(bpy.context, rig, frame=frame - k % 2, settings=settings)
            wall = time.perf_counter() - t0
            if not cleanup:
                samples.setdefault("retarget_without_cleanup", []).append(result.timings.get("retarget", 0.0))
                continue
            for k in STEPS:
                if k in result.timings:
                    samples[k].append(float(result.timings[k]))
            samples.setdefault("wall", []).append(wall)
    med = {k: statistics.median(v) for k, v in samples.items() if v}
    med["contact_cleanup"] = max(0.0, med.get("retarget", 0.0) - med.pop("retarget_without_cleanup", 0.0))
    api.clear(bpy.context, rig)
    return med


def time_extend(bpy, api, rig, frame: int, seconds: float = 6.0, runs: int = 3) -> dict:
    """Extend to `seconds` against one forecast, both warm, frames one apart in turn (median of `runs`)."""
    one, extended, blocks = [], [], []
    for k in range(runs):
        for settings, into in ((api.ForecastSettings(), one),
                               (api.ForecastSettings(extend=True, extend_to=seconds), extended)):
            t0 = time.perf_counter()
            result = api.forecast(bpy.context, rig, frame=frame - k % 2, settings=settings)
            into.append(time.perf_counter() - t0)
        blocks.append(result.timings["blocks"])
    api.clear(bpy.context, rig)
    median = statistics.median(extended)
    return {"seconds": seconds, "extend_s": median, "forecast_s": statistics.median(one),
            "ratio": median / statistics.median(one), "blocks_s": blocks[len(blocks) // 2]}


def time_live_updates(bpy, api, rig, frame: int, runs: int = 7) -> dict:
    """Live (ui/live.py) on the rig: one key before the frame changed, then the timer's step that
    forecasts again, timed from the start of the step to the keys written (the forecast's timings
    say when) and to its end, the empties, preview and motion paths shown (medians of `runs`)."""
    live = installed_module(api, "ui.live")
    keying = installed_module(api, "blender_data.keying")
    scene = bpy.context.scene
    scene.frame_set(frame)
    forecast, forecast_calls = live.api.forecast, []

    def noted_forecast(*args, **kwargs):            # when the step calls the forecast
        forecast_calls.append(time.perf_counter())
        return forecast(*args, **kwargs)

    live.api.forecast = noted_forecast
    live.start_live(bpy.context, rig)
    try:
        now = 0.0
        while live.live_update(bpy.context, now=now) != "forecast":
            now += 1.0
        bag = keying.existing_channelbag(rig, rig.animation_data.action)
        path, index = next((fc.data_path, fc.array_index) for fc in bag.fcurves
                           if "rotation" in fc.data_path and len(fc.keyframe_points) > 2)
        seconds, to_keys, reused = [], [], 0
        for k in range(runs):
            curve = keying.existing_channelbag(rig, rig.animation_data.action).fcurves.find(path, index=index)
            key = min(curve.keyframe_points, key=lambda kp: abs(kp.co.x - (frame - 10)))
            key.co.y += 0.02 if k % 2 == 0 else -0.02
            curve.update()
            assert live.live_update(bpy.context, now=now + 10 * k) == "waiting"
            started = time.perf_counter()
            forecast_calls.clear()
            assert live.live_update(bpy.context, now=now + 10 * k + 5) == "forecast"
            seconds.append(time.perf_counter() - started)
            result = live.last_forecast()
            to_keys.append(forecast_calls[0] - started + result.timings["keys_written"])
            reused += result.scene_reused
    finally:
        live.stop_live()
        live.api.forecast = forecast
    api.clear(bpy.context, rig)
    return {"live_update_s": statistics.median(to_keys), "live_update_shown_s": statistics.median(seconds),
            "runs": runs, "scene_reused": reused}


def time_keying(bpy, api, rig, frames: int = 60) -> dict:
    """Keying the rig's rotations over `frames` frames: the installed add-on's bulk helper against one
    `keyframe_insert` per bone, channel group and frame (on a scratch copy of the rig)."""
    keying = installed_module(api, "blender_data.keying")
    scene = bpy.context.scene
    copy = rig.copy()
    copy.animation_data_clear()
    scene.collection.objects.link(copy)
    bones = list(copy.pose.bones)
    start = scene.frame_current
    keys = 0
    t0 = time.perf_counter()
    for f in range(start + 1, start + frames + 1):
        for pb in bones:
            pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
            pb.keyframe_insert("rotation_quaternion", frame=f)
            keys += 4
    per_key = time.perf_counter() - t0
    copy.animation_data_clear()
    action = bpy.data.actions.new("Bench bulk")
    keying.assign_action(copy, action)
    bag = keying.channelbag(copy, action)
    t0 = time.perf_counter()
    xs = np.arange(start + 1, start + frames + 1, dtype=np.float64)
    for pb in bones:
        path = pb.path_from_id("rotation_quaternion")
        for i in range(4):
            fc = keying.ensure_fcurve(bag, path, i, pb.name)
            keying.add_keys(fc, xs, np.full(frames, 1.0 if i == 0 else 0.0))
    bulk = time.perf_counter() - t0
    copy.animation_data_clear()
    bpy.data.actions.remove(action)
    bpy.data.objects.remove(copy)
    return {"keys": keys, "per_key_keyframe_insert_s": per_key, "bulk_s": bulk,
            "speedup": per_key / max(bulk, 1e-9)}
