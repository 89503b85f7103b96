"""The demo scene, built in code (bpy): a generated room with stairs, a chair and a table, and a
skinned SMPL-X-named character keyed with a walk toward the chair.

`build_demo(bpy, api, world)` makes it from `model.world.demo_world.demo_world`; `run_demo(bpy, api,
out)` also forecasts from the last walked frame with the shipped weights, dresses the scene for its
pictures (demo_pictures.py: the past as ghosts, the paths, red contact markers, the strong part of
the contact map, a camera on the character and the chair), renders frames and the filmstrip
(Workbench), saves the .blend and checks the promises of the demo (heading to the chair, no foot in
the floor, no root in the furniture, the contact markers in the pictures). `build_character` (its
body: mannequin.py) is also the benchmark's character.

A developer tool that runs from the source tree (dev/ is not in the extension zip): `api` is the
installed extension's public API (`import contact_forecast`, see contact_forecast_addon/api.py).
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from model.skeleton import SMPLX22
from model.world.demo_world import DemoWorld, check_forecast, demo_world

from . import demo_pictures as pictures
from .demo_pictures import flat_material
from .mannequin import mannequin_mesh_arrays

# Each joint's bone points at this child joint; bones of the other joints (leaves) continue their
# parent's direction.
PRIMARY_CHILD = {"pelvis": "spine1", "spine1": "spine2", "spine2": "spine3", "spine3": "neck", "neck": "head",
                 "left_hip": "left_knee", "right_hip": "right_knee", "left_knee": "left_ankle",
                 "right_knee": "right_ankle", "left_ankle": "left_foot", "right_ankle": "right_foot",
                 "left_collar": "left_shoulder", "right_collar": "right_shoulder",
                 "left_shoulder": "left_elbow", "right_shoulder": "right_elbow",
                 "left_elbow": "left_wrist", "right_elbow": "right_wrist"}
LEAF_LENGTH = {"head": 0.2, "left_foot": 0.06, "right_foot": 0.06, "left_wrist": 0.09, "right_wrist": 0.09}
CAMERA_LENS = 30.0                      # mm, on the default 36 mm sensor
BODY_COLOUR = (0.62, 0.6, 0.56)        # a neutral light grey: the rig as forecast
BOX_COLOURS = {"floor": (0.55, 0.52, 0.48), "ceiling": (0.8, 0.8, 0.8), "wall": (0.78, 0.76, 0.72),
               "platform": (0.5, 0.45, 0.4), "step": (0.5, 0.45, 0.4), "furniture": (0.45, 0.3, 0.2),
               "step_box": (0.35, 0.45, 0.55), "clutter": (0.4, 0.5, 0.35)}


def bone_tails(heads: np.ndarray) -> np.ndarray:
    """[22, 3] tails for the 22 joint heads: at the primary child, or along the parent bone for leaves."""
    sk = SMPLX22
    tails = np.empty_like(heads)
    for j, name in enumerate(sk.joints):
        if name in PRIMARY_CHILD:
            tails[j] = heads[sk.index(PRIMARY_CHILD[name])]
        else:
            parent = heads[sk.parents[j]]
            d = heads[j] - parent
            d = d / max(np.linalg.norm(d), 1e-9)
            if name == "head":
                d = np.array([0.0, 0.0, 1.0])
            tails[j] = heads[j] + d * LEAF_LENGTH[name]
    return tails


def box_mesh_arrays(boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[K, 6] boxes → vertices [8K, 3] and quads [6K, 4] (outward faces)."""
    corners = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float)   # [8, 3]
    lo, hi = boxes[:, None, :3], boxes[:, None, 3:]
    verts = (lo + corners[None] * (hi - lo)).reshape(-1, 3)
    quads = np.array([[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]])
    faces = (quads[None] + 8 * np.arange(len(boxes))[:, None, None]).reshape(-1, 4)
    return verts, faces


def tube_mesh_arrays(heads: np.ndarray, tails: np.ndarray, radii: np.ndarray, sides: int = 8):
    """One capped prism per bone from head to tail: (vertices [B*2*sides, 3], faces as vertex index
    lists, the bone index of each vertex [B*2*sides])."""
    verts, faces, owner = [], [], []
    base = 0
    ang = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    for b, (h, t, r) in enumerate(zip(heads, tails, radii)):
        axis = t - h
        axis = axis / max(np.linalg.norm(axis), 1e-9)
        ref = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        u = np.cross(axis, ref)
        u /= np.linalg.norm(u)
        v = np.cross(axis, u)
        ring = np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v
        verts.append(np.concatenate([h + r * ring, t + 0.8 * r * ring]))
        owner += [b] * (2 * sides)
        for k in range(sides):
            k1 = (k + 1) % sides
            faces.append([base + k, base + k1, base + sides + k1, base + sides + k])
        faces.append([base + k for k in reversed(range(sides))])
        faces.append([base + sides + k for k in range(sides)])
        base += 2 * sides
    return np.concatenate(verts), faces, np.array(owner)


def _mesh_from_arrays(bpy, name: str, verts: np.ndarray, faces) -> object:
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(v) for v in verts], [], [list(map(int, f)) for f in faces])
    mesh.validate()
    return mesh


def add_boxes(bpy, name: str, boxes: np.ndarray, colour, collection) -> object:
    """One mesh object holding `boxes` [K, 6]."""
    verts, faces = box_mesh_arrays(np.asarray(boxes, float))
    obj = bpy.data.objects.new(name, _mesh_from_arrays(bpy, name, verts, faces))
    obj.data.materials.append(flat_material(bpy, f"{name} material", colour))
    collection.objects.link(obj)
    return obj


def build_character(bpy, rest_joints: np.ndarray, name: str = "Character", collection=None,
                    colour=BODY_COLOUR) -> object:
    """An armature with the 22 SMPL-X joints as bones (heads at `rest_joints` [22, 3], world metres,
    object at the origin) and a smooth body skinned to it (mannequin.py: one shaped capsule per bone,
    rigidly weighted to it; an Armature modifier)."""
    collection = collection or bpy.context.scene.collection
    sk = SMPLX22
    heads = np.asarray(rest_joints, float)
    tails = bone_tails(heads)
    arm = bpy.data.armatures.new(name)
    rig = bpy.data.objects.new(name, arm)
    collection.objects.link(rig)
    view_layer = bpy.context.view_layer
    for o in view_layer.objects:
        o.select_set(False)
    view_layer.objects.active = rig
    rig.select_set(True)
    bpy.ops.object.mode_set(mode='EDIT')
    bones = []
    for j, joint in enumerate(sk.joints):
        eb = arm.edit_bones.new(joint)
        eb.head, eb.tail = tuple(heads[j]), tuple(tails[j])
        bones.append(eb)
    for j, p in enumerate(sk.parents):
        if p >= 0:
            bones[j].parent = bones[p]
    bpy.ops.object.mode_set(mode='OBJECT')
    for pb in rig.pose.bones:
        pb.rotation_mode = 'QUATERNION'

    lateral = heads[sk.index("left_hip")] - heads[sk.index("right_hip")]
    verts, faces, owner = mannequin_mesh_arrays(heads, tails, sk.joints, lateral)
    body = bpy.data.objects.new(f"{name} body", _mesh_from_arrays(bpy, f"{name} body", verts, faces))
    body.data.shade_smooth()
    body.data.materials.append(flat_material(bpy, f"{name} skin", colour))
    collection.objects.link(body)
    for j, joint in enumerate(sk.joints):
        group = body.vertex_groups.new(name=joint)
        group.add([int(i) for i in np.nonzero(owner == j)[0]], 1.0, 'REPLACE')
    body.parent = rig
    mod = body.modifiers.new("Armature", 'ARMATURE')
    mod.object = rig
    return rig


def chair_points(world: DemoWorld) -> np.ndarray:
    """[4, 3] points that bound the chair walked to: its seat's front and back on the floor, the
    front of the seat and the top of the backrest (world metres)."""
    seat = world.seat
    back = seat.front - seat.depth * np.array([np.cos(seat.yaw), np.sin(seat.yaw)])
    floor = world.scene.levels[seat.level].z
    return np.array([[*seat.front, floor], [*back, floor], [*seat.front, seat.height], [*back, seat.height + 0.45]])


def frame_view(camera, world: DemoWorld, joints: np.ndarray, aspect: float = 16 / 9, chair: bool = True) -> None:
    """Place and aim `camera` (for pictures of `aspect`, width / height) to see the character's
    `joints` [K, J, 3] (in time order) and, with `chair`, the chair, from the side of their walk,
    with no wall, step or furniture in the way."""
    bounds = chair_points(world)
    here = world.joints[world.forecast_frame, 0]
    walk = joints[-1, 0, :2] - joints[0, 0, :2]          # seen from its side, the trail spreads across
    side = np.array([-walk[1], walk[0]])
    keys = np.array([here, joints[-1, 0]] + ([bounds[2:].mean(0)] if chair else []))
    solid = ~np.isin(world.kinds, ["floor", "ceiling"])
    points = np.concatenate([joints.reshape(-1, 3)] + ([bounds] if chair else []))
    # The sensor's width spans the longer side of the picture (sensor fit Auto).
    half_width = 0.5 * camera.data.sensor_width / camera.data.lens * min(aspect, 1.0)
    location, target = pictures.choose_view(points, keys, side, world.boxes[solid], half_width, aspect)
    camera.location = tuple(location)
    pictures.aim(camera, target)


def build_demo(bpy, api, world: DemoWorld) -> dict:
    """Build the demo in the current (empty) scene: the room's boxes by kind, the character with the
    walk keyed up to the forecast frame with `api` (the add-on's API), a camera and a light. Returns
    the objects by role."""
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 30, 1.0
    room = bpy.data.collections.new("Demo room")
    scene.collection.children.link(room)
    kinds = np.array(world.kinds)
    made = {}
    for kind in dict.fromkeys(world.kinds):
        obj = add_boxes(bpy, kind.replace("_", " ").title(), world.boxes[kinds == kind], BOX_COLOURS[kind], room)
        if kind == "ceiling":
            obj.hide_render = True          # still part of the scene the character senses
        made[kind] = obj

    joints = world.joints
    f = world.forecast_frame
    rig = build_character(bpy, joints[0])
    # The walk is keyed the way a forecast is keyed (no network), then baked into the rig's action:
    # model frame k is scene frame k + 2, after the rest pose (= the first frame) at frames 0-1.
    scene.frame_start = 0
    scene.frame_set(1)
    api.key_prediction(bpy.context, rig, joints[:f + 1], frame=1,
                       settings=api.ForecastSettings(contact_cleanup=False, blend_frames=0))
    api.apply(bpy.context, rig)
    scene.frame_start = 1
    scene.frame_end = f + 2 + 60
    scene.frame_set(f + 2)

    cam = bpy.data.objects.new("Demo camera", bpy.data.cameras.new("Demo camera"))
    scene.collection.objects.link(cam)
    cam.data.lens = CAMERA_LENS
    frame_view(cam, world, joints[max(f - 30, 0):f + 61])
    scene.camera = cam
    sun = bpy.data.objects.new("Demo light", bpy.data.lights.new("Demo light", 'SUN'))
    sun.rotation_euler = (0.6, 0.2, 0.8)
    scene.collection.objects.link(sun)
    made.update(rig=rig, camera=cam, light=sun)
    return made


def configure_workbench(scene, resolution=(640, 360)) -> None:
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.display.shading.light = 'STUDIO'
    scene.display.shading.color_type = 'MATERIAL'
    scene.render.image_settings.file_format = 'PNG'


def evaluated_heads(bpy, rig, frames, joints=None) -> np.ndarray:
    """World heads [len(frames), J, 3] of the named bones (default: the 22 joints) at scene frames."""
    joints = joints or SMPLX22.joints
    scene = bpy.context.scene
    out = []
    for fr in frames:
        scene.frame_set(int(fr))
        mw = np.array(rig.matrix_world)
        heads = np.array([tuple(rig.pose.bones[j].head) for j in joints])
        out.append(heads @ mw[:3, :3].T + mw[:3, 3])
    return np.array(out)


def stage_pictures(bpy, world: DemoWorld, made: dict, result, frame: int, panel_aspect: float = 1.0) -> dict:
    """Dress the forecast demo for its pictures (demo_pictures.py): ghosts of the body over the
    observed second, the past and forecast root paths on the ground, red contact markers, the
    contact map only where it is strong, the camera framing the past, the forecast and the chair, and
    the filmstrip's camera (panels of `panel_aspect`) on the character. `frame` is the last observed
    scene frame. Returns the objects made by role."""
    pictures_collection = bpy.data.collections.new("Demo pictures")
    bpy.context.scene.collection.children.link(pictures_collection)
    rig = made["rig"]
    body = next(o for o in rig.children if o.type == 'MESH')
    past_frames = np.arange(frame - 29, frame + 1)
    past = evaluated_heads(bpy, rig, past_frames)
    ghosts = pictures.add_ghosts(bpy, body, past_frames[[1, 8, 15, 22]], pictures_collection)
    past_path = pictures.add_path(bpy, "Demo past path", pictures.ground_path(past), pictures.PAST_PATH_COLOUR,
                                  pictures_collection)
    future = np.concatenate([past[-1:], result.joints])
    future_path = pictures.add_path(bpy, "Demo forecast path", pictures.ground_path(future),
                                    pictures.FORECAST_PATH_COLOUR, pictures_collection)
    markers = pictures.add_contact_markers(bpy, result.contact_empties, pictures_collection)
    preview = bpy.data.objects.get(result.preview or "")
    if preview is not None:
        pictures.only_strong_contacts(bpy, preview)
    motion = np.concatenate([past, result.joints])
    frame_view(made["camera"], world, motion)
    # The filmstrip's own camera: closer, on the character alone.
    film = bpy.data.objects.new("Demo filmstrip camera", bpy.data.cameras.new("Demo filmstrip camera"))
    pictures_collection.objects.link(film)
    film.data.lens = CAMERA_LENS
    frame_view(film, world, motion, aspect=panel_aspect, chair=False)
    return {"ghosts": ghosts, "past_path": past_path, "forecast_path": future_path, "markers": markers,
            "preview": preview, "filmstrip_camera": film}


def run_demo(bpy, api, out: Path, seed: int = 0, render_frames=(10, 30, 60), resolution=(640, 360),
             panel_resolution=(320, 320)) -> dict:
    """Build the demo, forecast with the shipped weights through `api` (the add-on's API), render the
    frames `render_frames` after the last observed one and the filmstrip, and save into `out`;
    returns the report (timings, checks of the forecast and of the pictures, files). The scene is
    built in the current, empty file."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    world = demo_world(seed)
    made = build_demo(bpy, api, world)
    rig = made["rig"]
    frame = world.forecast_frame + 2
    t1 = time.perf_counter()
    result = api.forecast(bpy.context, rig, frame=frame, settings=api.ForecastSettings(seed=seed))
    t2 = time.perf_counter()
    frames = result.frames.astype(int)
    heads = evaluated_heads(bpy, rig, frames)
    feet = heads[:, [SMPLX22.index(n) for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")]]
    checks = check_forecast(world, heads[:, 0], feet)

    staged = stage_pictures(bpy, world, made, result, frame, panel_resolution[0] / panel_resolution[1])
    scene = bpy.context.scene
    configure_workbench(scene, resolution)
    shown = {}
    fps = scene.render.fps / scene.render.fps_base
    for k in render_frames:
        path = out / f"forecast_{int(k):02d}.png"
        shown[str(path)] = pictures.render_frame(bpy, frame + int(k), path, f"forecast +{int(k) / fps:.2f} s")
    filmstrip = out / "filmstrip.png"
    panels = pictures.render_filmstrip(bpy, staged, frame, filmstrip, panel_resolution)
    pictured = pictures.picture_checks(bpy, {**shown, **panels}, filmstrip, panel_resolution)
    checks["pictures"] = {k: v for k, v in pictured.items() if k != "problems"}
    checks["problems"] += pictured["problems"]
    checks["ok"] = not checks["problems"]
    renders = list(shown)
    scene.frame_set(frame)
    blend = out / "demo.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    report = {"scene_seed": world.seed, "forecast_frame": frame, "frames_keyed": int(len(frames)),
              "contacts_found": result.contacts_found, "warnings": list(result.warnings),
              "timings_s": {"build": t1 - t0, "forecast": t2 - t1, **{k: float(v) for k, v in result.timings.items()
                                                                         if not isinstance(v, list)}},
              "checks": checks, "blend": str(blend), "renders": renders,
              "filmstrip": str(filmstrip)}
    (out / "demo_report.json").write_text(json.dumps(report, indent=1))
    return report
