"""The demo scene, built in code (bpy): a generated room with stairs, a chair and a table, and a
skinned SMPL-X-named character keyed with a walk toward the chair.

`build_demo(bpy, api, world)` makes it from `model.world.demo_world.demo_world`; `run_demo(bpy, api,
out)` also forecasts from the last walked frame with the shipped weights, renders preview frames
(Workbench), saves the .blend and checks the promises of the demo (heading to the chair, no foot in
the floor, no root in the furniture). `build_character` is also the benchmark's character.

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

# Each joint's bone points at this child joint; bones of the other joints (leaves) continue their
# parent's direction.
PRIMARY_CHILD = {"pelvis": "spine1", "spine1": "spine2", "spine2": "spine3", "spine3": "neck", "neck": "head",
                 "left_hip": "left_knee", "right_hip": "right_knee", "left_knee": "left_ankle",
                 "right_knee": "right_ankle", "left_ankle": "left_foot", "right_ankle": "right_foot",
                 "left_collar": "left_shoulder", "right_collar": "right_shoulder",
                 "left_shoulder": "left_elbow", "right_shoulder": "right_elbow",
                 "left_elbow": "left_wrist", "right_elbow": "right_wrist"}
LEAF_LENGTH = {"head": 0.2, "left_foot": 0.06, "right_foot": 0.06, "left_wrist": 0.09, "right_wrist": 0.09}
# Limb thickness (m) of the skin around each bone.
RADIUS = {"pelvis": 0.13, "spine1": 0.13, "spine2": 0.13, "spine3": 0.13, "neck": 0.055, "head": 0.095,
          "hip": 0.075, "knee": 0.055, "ankle": 0.04, "foot": 0.03, "collar": 0.05, "shoulder": 0.045,
          "elbow": 0.038, "wrist": 0.03}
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


def _radius(name: str) -> float:
    return RADIUS.get(name, RADIUS.get(name.split("_", 1)[-1], 0.04))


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


def _material(bpy, name: str, colour) -> object:
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    mat.diffuse_color = (*colour, 1.0)                   # Workbench and the Solid view
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True                             # always on (and deprecated) from 5.0
    bsdf = mat.node_tree.nodes.get("Principled BSDF") if mat.node_tree else None
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
    return mat


def add_boxes(bpy, name: str, boxes: np.ndarray, colour, collection) -> object:
    """One mesh object holding `boxes` [K, 6]."""
    verts, faces = box_mesh_arrays(np.asarray(boxes, float))
    obj = bpy.data.objects.new(name, _mesh_from_arrays(bpy, name, verts, faces))
    obj.data.materials.append(_material(bpy, f"{name} material", colour))
    collection.objects.link(obj)
    return obj


def build_character(bpy, rest_joints: np.ndarray, name: str = "Character", collection=None,
                    colour=(0.85, 0.55, 0.35)) -> object:
    """An armature with the 22 SMPL-X joints as bones (heads at `rest_joints` [22, 3], world metres,
    object at the origin) and a mesh skinned to it (one tube per bone, an Armature modifier)."""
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

    radii = np.array([_radius(n) for n in sk.joints])
    verts, faces, owner = tube_mesh_arrays(heads, tails, radii)
    body = bpy.data.objects.new(f"{name} body", _mesh_from_arrays(bpy, f"{name} body", verts, faces))
    body.data.materials.append(_material(bpy, f"{name} skin", colour))
    collection.objects.link(body)
    for j, joint in enumerate(sk.joints):
        group = body.vertex_groups.new(name=joint)
        group.add([int(i) for i in np.nonzero(owner == j)[0]], 1.0, 'REPLACE')
    body.parent = rig
    mod = body.modifiers.new("Armature", 'ARMATURE')
    mod.object = rig
    return rig


def _look_at(camera, target) -> None:
    from mathutils import Vector

    direction = Vector(tuple(target)) - camera.location
    camera.rotation_euler = direction.to_track_quat('-Z', 'Y').to_euler()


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

    # The camera looks down from above the (unrendered) ceiling, behind and beside the character,
    # so the room's walls do not hide the walk to the chair.
    here, chair = joints[f, 0], np.asarray(world.seat.front, float)
    ahead = (chair - here[:2]) / max(np.linalg.norm(chair - here[:2]), 1e-9)
    side = np.array([-ahead[1], ahead[0]])
    look = np.r_[here[:2] + 0.5 * (chair - here[:2]), here[2] - 0.6]
    cam = bpy.data.objects.new("Demo camera", bpy.data.cameras.new("Demo camera"))
    scene.collection.objects.link(cam)
    cam.location = tuple(np.r_[look[:2] - 2.6 * ahead + 1.4 * side, world.scene.ceiling + 1.6])
    cam.data.lens = 22
    _look_at(cam, look)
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


def _show_in_renders(bpy, result, marker_radius: float = 0.05, point_radius: float = 0.035) -> None:
    """Empties never render: give each contact empty a small red ball as a child (it shrinks with the
    empty when the joint is out of contact), and draw the contact-map points larger."""
    import bmesh

    mesh = bpy.data.meshes.new("Demo contact marker")
    bm = bmesh.new()
    bmesh.ops.create_icosphere(bm, subdivisions=2, radius=marker_radius)
    bm.to_mesh(mesh)
    bm.free()
    mesh.materials.append(_material(bpy, "Demo contact marker", (0.9, 0.1, 0.1)))
    for name in result.contact_empties:
        empty = bpy.data.objects[name]
        marker = bpy.data.objects.new(f"{name} marker", mesh)
        marker.parent = empty
        bpy.context.scene.collection.objects.link(marker)
    preview = bpy.data.objects.get(result.preview or "")
    for mod in getattr(preview, "modifiers", []):
        group = getattr(mod, "node_group", None)
        for item in getattr(getattr(group, "interface", None), "items_tree", []):
            if getattr(item, "name", "") == "Radius" and getattr(item, "in_out", "") == "INPUT":
                mod[item.identifier] = point_radius


def run_demo(bpy, api, out: Path, seed: int = 0, render_frames=(10, 30, 60), resolution=(640, 360)) -> dict:
    """Build the demo, forecast with the shipped weights through `api` (the add-on's API), render and
    save into `out`; returns the report (timings, checks, files). The scene is built in the current,
    empty file."""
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

    _show_in_renders(bpy, result)
    scene = bpy.context.scene
    configure_workbench(scene, resolution)
    renders = []
    for k in render_frames:
        scene.frame_set(frame + int(k))
        path = out / f"forecast_{int(k):02d}.png"
        scene.render.filepath = str(path)
        bpy.ops.render.render(write_still=True)
        renders.append(str(path))
    scene.frame_set(frame)
    blend = out / "demo.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    report = {"scene_seed": world.seed, "forecast_frame": frame, "frames_keyed": int(len(frames)),
              "contacts_found": result.contacts_found, "warnings": list(result.warnings),
              "timings_s": {"build": t1 - t0, "forecast": t2 - t1, **{k: float(v) for k, v in result.timings.items()}},
              "checks": checks, "blend": str(blend), "renders": renders}
    (out / "demo_report.json").write_text(json.dumps(report, indent=1))
    return report
