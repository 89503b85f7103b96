"""Scene sampling in large scenes (bpy): the demo's room and walk plus one of

- `instances`: 2,000 collection instances of a 9,800-triangle prop within 3 m of the character (19.6 M
  triangles),
- `duplicates`: the same as 2,000 linked duplicates (objects sharing one mesh),
- `floor`: a 12 m floor subdivided by a modifier into 8.4 M triangles,

timed in its own process (`make bench` runs one per scene): the sampling step of the first forecast, of
warm forecasts (median), and of the first forecast after an edit of the big mesh; and the forecasts'
increase in resident memory over the scene as built (Linux: the peak is reset before the first forecast).

A developer tool run from the source tree (dev/ is not in the extension zip).
"""
from __future__ import annotations

import statistics
import time

import numpy as np

from model.world.demo_world import demo_world

from .demo_scene import build_demo
from .whole_path_bench import ground_plane

SCENES = ("instances", "duplicates", "floor")


def _prop_mesh(bpy):
    import bmesh

    mesh = bpy.data.meshes.new("Large prop")
    bm = bmesh.new()
    bmesh.ops.create_uvsphere(bm, u_segments=70, v_segments=71, radius=0.12)      # 2 * 70 * 70 = 9,800 triangles
    bm.to_mesh(mesh)
    bm.free()
    return mesh


def _positions(root, count: int, rng):
    """`count` points within 3 m of root, above the floor."""
    out = []
    while len(out) < count:
        p = rng.uniform(-3.0, 3.0, size=3)
        if p @ p <= 9.0 and root[2] + p[2] > 0.1:
            out.append(root + p)
    return out


def build_large_scene(bpy, api, kind: str, seed: int = 0, count: int = 2000) -> dict:
    """The demo scene plus `kind`'s geometry. Returns the rig, the forecast frame and the mesh to edit."""
    world = demo_world(seed)
    made = build_demo(bpy, api, world)
    scene = bpy.context.scene
    extra = bpy.data.collections.new("Large geometry")
    scene.collection.children.link(extra)
    root = np.asarray(world.joints[world.forecast_frame, 0], float)
    rng = np.random.default_rng(seed)
    if kind == "floor":
        floor = ground_plane(bpy, (root[0], root[1], -0.02), 12.0, 11, extra)
        edited, shown = floor.data, [floor]
    elif kind in ("instances", "duplicates"):
        edited = _prop_mesh(bpy)
        props = bpy.data.collections.new("Large props")
        if kind == "instances":
            props.objects.link(bpy.data.objects.new("Large prop", edited))
        for i, p in enumerate(_positions(root, count, rng)):
            if kind == "instances":
                ob = bpy.data.objects.new(f"Large prop instance {i}", None)
                ob.instance_type = 'COLLECTION'
                ob.instance_collection = props
            else:
                ob = bpy.data.objects.new(f"Large prop duplicate {i}", edited)
            ob.location = tuple(p)
            extra.objects.link(ob)
        shown = list(extra.objects)
    else:
        raise ValueError(f"unknown large scene {kind!r}; one of {', '.join(SCENES)}")
    return {**made, "frame": world.forecast_frame + 2, "edited": edited, "shown": shown}


def _memory(field: str) -> int:
    """VmRSS or VmHWM of this process in bytes (0 where /proc is not there)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def _reset_peak() -> None:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass


def _evaluate(bpy, objects) -> float:
    """Seconds Blender takes to evaluate the objects' meshes (a subdivision modifier computes its result
    when it is first asked for): Blender's own work, before the forecast's, as the viewport does it."""
    t0 = time.perf_counter()
    depsgraph = bpy.context.evaluated_depsgraph_get()
    for ob in objects[:1]:
        if ob.type == 'MESH':
            len(ob.evaluated_get(depsgraph).data.vertices)
    return time.perf_counter() - t0


def time_large_scene(bpy, api, built: dict, runs: int = 5) -> dict:
    """Seconds of the sampling step: first forecast, warm (median of `runs`), first after an edit; MB of
    resident memory the forecasts added; Blender's own evaluation of the big mesh before each."""
    from .whole_path_bench import evaluated_triangles

    rig, frame = built["rig"], built["frame"]
    evaluation = _evaluate(bpy, built["shown"])
    triangles = evaluated_triangles(bpy)
    before = _memory("VmRSS")
    _reset_peak()

    def sample_seconds(earlier: int = 0):
        t0 = time.perf_counter()
        result = api.forecast(bpy.context, rig, frame=frame - earlier)
        return result.timings["sample_scene"], time.perf_counter() - t0, result

    first, first_total, result = sample_seconds()
    # Frames one apart in turn: the character moved, so each warm forecast samples (the same frame
    # again would reuse the last sample: `reused_sample_s`).
    warm = [sample_seconds(1 - k % 2)[:2] for k in range(runs)]
    reused, _, again = sample_seconds(1 - (runs - 1) % 2)
    assert again.scene_reused, "the scene sample of an unchanged scene was not reused"
    mesh = built["edited"]
    mesh.vertices[0].co.z += 0.001
    mesh.update()
    evaluation_after_edit = _evaluate(bpy, built["shown"])
    edited, _, _ = sample_seconds()
    peak = _memory("VmHWM")
    api.clear(bpy.context, rig)
    return {"triangles": triangles, "first_sample_s": first, "first_forecast_s": first_total,
            "warm_sample_s": statistics.median(w[0] for w in warm),
            "warm_forecast_s": statistics.median(w[1] for w in warm), "after_edit_sample_s": edited,
            "reused_sample_s": reused, "blender_evaluation_s": evaluation,
            "blender_evaluation_after_edit_s": evaluation_after_edit,
            "memory_increase_mb": max(0, peak - before) / 2 ** 20, "points": len(result.scene_points),
            "contacts_found": result.contacts_found}
