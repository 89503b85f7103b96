"""What the demo's pictures show, and their self-check: the past as fading ghosts of the body and a
path on the ground, the forecast path, red contact markers on the touched surfaces, the contact map
only where it is above MAP_THRESHOLD, a camera that frames the character and the chair, the
filmstrip (past | forecast at 0.5, 1, 1.5, 2 s), and the count of marker-red pixels in a frame.

The contact map is recoloured here from cool (small contact values) to yellow (touching), so red in
a demo picture is only ever a contact marker. The numpy parts (camera placement, red pixels, panel
composition) are plain functions; bpy comes in as an argument.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

MARKER_RED = (1.0, 0.01, 0.01)          # linear; nothing else in the demo is this red
MARKER_RADIUS = 0.07                    # m
MAP_THRESHOLD = 0.1                     # contact values below this are not drawn (≈ 0.43 m from every joint)
MAP_RAMP = ((0.0, (0.35, 0.62, 0.95)), (0.5, (0.15, 0.8, 0.75)), (1.0, (1.0, 0.85, 0.1)))   # linear
PAST_COLOUR = (0.3, 0.45, 0.75)         # the ghosts of the observed second, fading with age
PAST_PATH_COLOUR = (0.25, 0.35, 0.6)
FORECAST_PATH_COLOUR = (0.95, 0.45, 0.05)
FILMSTRIP_SECONDS = (0.5, 1.0, 1.5, 2.0)


def is_marker_red(rgb: np.ndarray) -> np.ndarray:
    """[..., 3] display colours in 0..1 → [...] bool: the shaded marker red (strong red, little else)."""
    rgb = np.asarray(rgb, np.float64)
    r, other = rgb[..., 0], rgb[..., 1:3].max(-1)
    return (r > 0.3) & (other < 0.15) & (r > 3.0 * other)


def red_pixel_count(rgb: np.ndarray) -> int:
    return int(is_marker_red(rgb).sum())


def image_rgb(bpy, path) -> np.ndarray:
    """A PNG's display colours [H, W, 3] in 0..1, bottom row first (Blender's order)."""
    image = bpy.data.images.load(str(path), check_existing=False)
    try:
        w, h = image.size
        pixels = np.empty(w * h * image.channels, np.float32)
        image.pixels.foreach_get(pixels)
        return pixels.reshape(h, w, image.channels)[..., :3].copy()
    finally:
        bpy.data.images.remove(image)


def write_rgb(bpy, rgb: np.ndarray, path) -> None:
    """Write display colours [H, W, 3] (bottom row first) as a PNG."""
    h, w = rgb.shape[:2]
    image = bpy.data.images.new(Path(path).stem, w, h, alpha=False)
    try:
        rgba = np.concatenate([rgb, np.ones((h, w, 1), np.float32)], -1).astype(np.float32)
        image.pixels.foreach_set(rgba.ravel())
        image.filepath_raw, image.file_format = str(path), 'PNG'
        image.save()
    finally:
        bpy.data.images.remove(image)


def side_by_side(panels: list, gap: int = 4, gap_value: float = 1.0) -> np.ndarray:
    """Panels [H, W, 3] (the same H) left to right with `gap` columns of `gap_value` between them."""
    h = panels[0].shape[0]
    spacer = np.full((h, gap, 3), gap_value, np.float32)
    parts = [panels[0]]
    for p in panels[1:]:
        parts += [spacer, p]
    return np.concatenate(parts, axis=1)


def filmstrip_size(panel_size, panels: int = 1 + len(FILMSTRIP_SECONDS), gap: int = 4) -> tuple[int, int]:
    w, h = panel_size
    return panels * w + (panels - 1) * gap, h


def view_distance(points: np.ndarray, target: np.ndarray, direction: np.ndarray, half_width: float,
                  aspect: float, margin: float = 1.2) -> float:
    """The smallest distance back from `target` along the unit view `direction` [3] at which a camera
    of horizontal half-field tan `half_width` and `aspect` (width / height) sees every point [N, 3]."""
    w = np.asarray(direction, float)
    right = np.cross(w, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, w)
    q = np.asarray(points, float) - target
    tx, ty = half_width / margin, half_width / aspect / margin
    need = np.maximum(np.abs(q @ right) / tx, np.abs(q @ up) / ty) - q @ w
    return float(need.max())


def segments_hit_boxes(a: np.ndarray, b: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """[S] bool: whether the segment a[s] → b[s] (each [S, 3]) passes through any box [K, 6]."""
    a, b = np.asarray(a, float)[:, None], np.asarray(b, float)[:, None]
    d = b - a
    safe = np.where(np.abs(d) < 1e-12, 1e-12, d)
    t0 = (boxes[None, :, :3] - a) / safe
    t1 = (boxes[None, :, 3:] - a) / safe
    enter = np.minimum(t0, t1).max(-1)
    leave = np.maximum(t0, t1).min(-1)
    return ((enter < leave) & (leave > 0) & (enter < 1)).any(-1)


def choose_view(points: np.ndarray, keys: np.ndarray, side: np.ndarray, boxes: np.ndarray, half_width: float,
                aspect: float) -> tuple[np.ndarray, np.ndarray]:
    """Camera location and look target framing `points` [N, 3]: from `side` [2] (preferred), at the
    lowest elevation and nearest turn from it whose lines of sight to `keys` [M, 3] miss `boxes`
    [K, 6]; straight down when none does."""
    lo, hi = points.min(0), points.max(0)
    target = 0.5 * (lo + hi)
    side = np.asarray(side, float) / np.linalg.norm(side)
    base = np.arctan2(side[1], side[0])
    for elevation in np.radians([40, 50, 60, 70, 80]):
        for turn in np.radians([0, 20, -20, 40, -40, 180, 160, -160]):
            az = base + turn
            w = -np.array([np.cos(az) * np.cos(elevation), np.sin(az) * np.cos(elevation), np.sin(elevation)])
            cam = target - view_distance(points, target, w, half_width, aspect) * w
            ends = cam + 0.95 * (keys - cam)
            if not segments_hit_boxes(np.repeat(cam[None], len(keys), 0), ends, boxes).any():
                return cam, target
    w = np.array([1e-3, 0.0, -1.0]) / np.linalg.norm([1e-3, 0.0, -1.0])
    return target - view_distance(points, target, w, half_width, aspect) * w, target


def aim(camera, target) -> None:
    from mathutils import Vector

    direction = Vector(tuple(target)) - camera.location
    camera.rotation_euler = direction.to_track_quat('-Z', 'Y').to_euler()


def flat_material(bpy, name: str, colour, alpha: float = 1.0):
    """A material for Workbench (its viewport colour, with alpha) and the other engines."""
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    mat.diffuse_color = (*colour, alpha)
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True                             # always on (and deprecated) from 5.0
    bsdf = mat.node_tree.nodes.get("Principled BSDF") if mat.node_tree else None
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
        bsdf.inputs["Alpha"].default_value = alpha
    return mat


# -- bpy -----------------------------------------------------------------------------------------------------

def add_ghosts(bpy, body, frames, collection, colour=PAST_COLOUR) -> list:
    """Static copies of the skinned `body` as evaluated at scene `frames` (oldest first), fading from
    nearly clear to half opaque; the scene is left at its current frame."""
    scene = bpy.context.scene
    now = scene.frame_current
    ghosts = []
    for i, fr in enumerate(frames):
        scene.frame_set(int(fr))
        evaluated = body.evaluated_get(bpy.context.evaluated_depsgraph_get())
        mesh = bpy.data.meshes.new_from_object(evaluated)
        mesh.materials.clear()
        alpha = 0.15 + 0.35 * (i + 1) / len(frames)
        mesh.materials.append(flat_material(bpy, f"Demo past {i}", colour, alpha))
        ghost = bpy.data.objects.new(f"Demo past frame {int(fr)}", mesh)
        ghost.matrix_world = body.matrix_world.copy()
        collection.objects.link(ghost)
        ghosts.append(ghost)
    scene.frame_set(now)
    return ghosts


def add_path(bpy, name: str, points: np.ndarray, colour, collection, radius: float = 0.012) -> object:
    """A tube along `points` [K, 3] (world metres), as a bevelled curve."""
    curve = bpy.data.curves.new(name, 'CURVE')
    curve.dimensions, curve.bevel_depth, curve.bevel_resolution = '3D', radius, 2
    spline = curve.splines.new('POLY')
    spline.points.add(len(points) - 1)
    co = np.concatenate([np.asarray(points, np.float32), np.ones((len(points), 1), np.float32)], 1)
    spline.points.foreach_set("co", co.ravel())
    curve.materials.append(flat_material(bpy, name, colour))
    obj = bpy.data.objects.new(name, curve)
    collection.objects.link(obj)
    return obj


def ground_path(joints: np.ndarray, lift: float = 0.015) -> np.ndarray:
    """[K, J, 3] joints → [K, 3] the root path on the ground: the pelvis's xy at the height of the
    lowest joint of each frame (the standing foot), a little above it."""
    return np.c_[joints[:, 0, :2], joints[..., 2].min(1) + lift]


def add_contact_markers(bpy, empties, collection) -> list:
    """A red ball on each contact empty (empties never render); it shrinks with the empty when its
    joint is out of contact."""
    import bmesh

    mesh = bpy.data.meshes.new("Demo contact marker")
    bm = bmesh.new()
    bmesh.ops.create_icosphere(bm, subdivisions=3, radius=MARKER_RADIUS)
    bm.to_mesh(mesh)
    bm.free()
    mesh.shade_smooth()
    mesh.materials.append(flat_material(bpy, "Demo contact marker", MARKER_RED))
    markers = []
    for name in empties:
        marker = bpy.data.objects.new(f"{name} marker", mesh)
        marker.parent = bpy.data.objects[name]
        collection.objects.link(marker)
        markers.append(marker)
    return markers


def markers_shown(bpy, empties) -> int:
    """How many contact empties are in contact (scaled up) at the current frame."""
    return sum(bpy.data.objects[n].matrix_world.to_scale().length > 1e-3 for n in empties)


def only_strong_contacts(bpy, preview, threshold: float = MAP_THRESHOLD, radius: float = 0.04) -> None:
    """Show the contact-map preview only where the contact value reaches `threshold` (a multiple of
    the preview's colour step, 1 / BINS), in MAP_RAMP's colours: the viewport colours of the preview's
    step materials (what Workbench draws) change, the steps below `threshold` become fully clear. The
    preview's data and nodes stay the add-on's; only the demo's look changes."""
    from ..write.preview import BINS

    own = next(m for m in preview.modifiers if m.type == 'NODES')
    for item in own.node_group.interface.items_tree:
        if item.name == "Radius" and item.in_out == 'INPUT':
            own[item.identifier] = radius
    positions = np.array([p for p, _ in MAP_RAMP])
    steps = sorted((m for m in bpy.data.materials if m.name.startswith(f"{preview.name} ")), key=lambda m: m.name)
    for k, step in enumerate(steps):
        shown = (k + 0.5) / BINS > threshold
        centre = (k + 0.5 - threshold * BINS) / (BINS - threshold * BINS)         # the shown steps span the ramp
        rgb = [np.interp(centre, positions, [c[i] for _, c in MAP_RAMP]) for i in range(3)]
        step.diffuse_color = (*rgb, 1.0 if shown else 0.0)


def render_frame(bpy, frame: int, path, label: str) -> int:
    """Render scene `frame` (Workbench, as configured) into the PNG `path` with `label` stamped on it;
    returns how many contact markers it should show (contact empties in contact there)."""
    scene = bpy.context.scene
    scene.frame_set(int(frame))
    render = scene.render
    for field in ("date", "time", "render_time", "frame", "frame_range", "memory", "hostname", "camera",
                  "lens", "scene", "marker", "filename", "sequencer_strip", "labels"):
        setattr(render, f"use_stamp_{field}", False)
    render.use_stamp, render.use_stamp_note, render.stamp_note_text = True, True, label
    render.stamp_font_size = max(12, render.resolution_y // 18)
    render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    render.use_stamp = False
    empties = [o for o in scene.objects if o.type == 'EMPTY' and any(c.name.endswith(" marker") for c in o.children)]
    return markers_shown(bpy, [o.name for o in empties])


def render_filmstrip(bpy, staged: dict, frame: int, path, panel_size=(320, 320)) -> dict:
    """The filmstrip `path`: the past (scene `frame`, the last observed, with the ghosts and the past
    path only) | the forecast at FILMSTRIP_SECONDS; panels of `panel_size` rendered with Workbench
    through staged["filmstrip_camera"] (default: the scene's) next to it (<name>_panel_<k>.png) and
    composed side by side. Returns {panel path: markers expected}."""
    scene = bpy.context.scene
    path = Path(path)
    size, camera = (scene.render.resolution_x, scene.render.resolution_y), scene.camera
    scene.render.resolution_x, scene.render.resolution_y = panel_size
    scene.camera = staged.get("filmstrip_camera") or camera
    fps = scene.render.fps / scene.render.fps_base
    forecast_only = [staged["forecast_path"], staged["preview"]]
    panels = {}
    try:
        for obj in forecast_only:
            if obj is not None:
                obj.hide_render = True
        first = path.with_name(f"{path.stem}_panel_0.png")
        panels[str(first)] = render_frame(bpy, frame, first, "past 1 s")
        for obj in forecast_only:
            if obj is not None:
                obj.hide_render = False
        for k, seconds in enumerate(FILMSTRIP_SECONDS, 1):
            panel = path.with_name(f"{path.stem}_panel_{k}.png")
            panels[str(panel)] = render_frame(bpy, frame + round(seconds * fps), panel, f"forecast +{seconds:g} s")
    finally:
        scene.render.resolution_x, scene.render.resolution_y = size
        scene.camera = camera
    write_rgb(bpy, side_by_side([image_rgb(bpy, p) for p in panels]), path)
    return panels


def picture_checks(bpy, frames: dict, filmstrip, panel_size, min_fraction: float = 5e-5) -> dict:
    """The demo's promises of its pictures: every frame in `frames` ({PNG path: contact markers it
    should show}) that should show markers has marker-red pixels (at least `min_fraction` of it, and
    4), and the filmstrip exists, panel_size × (1 + len(FILMSTRIP_SECONDS)) panels in size.
    Returns {"marker_pixels": {file name: count}, "filmstrip_size", "problems"}."""
    counts, problems = {}, []
    for png, expected in frames.items():
        rgb = image_rgb(bpy, png)
        counts[Path(png).name] = red_pixel_count(rgb)
        least = max(4, int(min_fraction * rgb.shape[0] * rgb.shape[1]))
        if expected and counts[Path(png).name] < least:
            problems.append(f"{Path(png).name} shows {expected} contact(s) but only {counts[Path(png).name]} "
                            f"marker-red pixels (at least {least})")
    size = None
    if not Path(filmstrip).is_file():
        problems.append(f"the filmstrip {filmstrip} was not written")
    else:
        size = list(image_rgb(bpy, filmstrip).shape[1::-1])
        if tuple(size) != filmstrip_size(panel_size):
            problems.append(f"the filmstrip is {size[0]}x{size[1]} pixels, not {filmstrip_size(panel_size)}")
    return {"marker_pixels": counts, "filmstrip_size": size, "problems": problems}
