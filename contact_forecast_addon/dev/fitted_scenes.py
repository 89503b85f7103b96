"""A picture of scenes fitted around real clips (model/world/fitted_room.py), rendered with bpy:

    python -m contact_forecast_addon.dev.fitted_scenes --root ../shared/data/cmu --out docs/fitted_scenes.png

Each panel is one training clip in its first fitted scene: the boxes coloured by kind (fitted supports,
seats, walls and bars among them; the ceiling and the walls towards the camera left out), the body as
sticks at a few frames, light to dark in time. Workbench, headless; a developer tool (dev/ is not in
the extension zip).
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from model.data import cmu as cmu_data
from model.skeleton import SMPLX22
from model.world.fitted_room import fitted_sequence
from model.world.scenes import KIND_NAMES

from .demo_scene import BOX_COLOURS, add_boxes, configure_workbench, tube_mesh_arrays

CLIPS = ("01_06", "01_02", "03_03")         # climb and sit; climb; uneven terrain
ROLE_COLOURS = {"seat": (0.75, 0.35, 0.2), "table": (0.6, 0.4, 0.25), "wall": (0.3, 0.55, 0.7),
                "bar": (0.8, 0.7, 0.2), "step": (0.35, 0.45, 0.55), "platform": (0.45, 0.5, 0.6)}


def _aim_camera(camera, target) -> None:
    from mathutils import Vector

    direction = Vector(tuple(target)) - camera.location
    camera.rotation_euler = direction.to_track_quat('-Z', 'Y').to_euler()


def _sticks(bpy, name, joints, colour, collection):
    """The skeleton at one frame [22, 3] as one mesh of tubes, parent to child."""
    parents = np.array(SMPLX22.parents)
    child = np.nonzero(parents >= 0)[0]
    radii = np.full(len(child), 0.025)
    verts, faces, _ = tube_mesh_arrays(joints[parents[child]], joints[child], radii)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(v) for v in verts], [], [tuple(int(i) for i in f) for f in faces])
    material = bpy.data.materials.new(f"{name} material")
    material.diffuse_color = (*colour, 1.0)
    mesh.materials.append(material)
    obj = bpy.data.objects.new(name, mesh)
    collection.objects.link(obj)


def render_panel(bpy, seq, path: Path, frames: int = 7, resolution=(640, 480)) -> dict:
    """Render `seq` in its first fitted scene to `path` (PNG); returns what was fitted."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    _, fit = fitted_sequence(seq, 0)
    joints = seq.joints.astype(float)
    centre = np.r_[(joints[:, 0, :2].min(0) + joints[:, 0, :2].max(0)) / 2, 0.6]
    toward = np.array((-0.8, -1.0)) / np.linalg.norm((-0.8, -1.0))        # from the centre to the camera
    room = bpy.data.collections.new("Fitted scene")
    scene.collection.children.link(room)
    mids = (fit.boxes[:, :2] + fit.boxes[:, 3:5]) / 2
    for k, (box, kind, role) in enumerate(zip(fit.boxes, fit.kinds, fit.roles)):
        if role == "ceiling" or (role == "room wall" and (mids[k] - centre[:2]) @ toward > 0):
            continue
        colour = ROLE_COLOURS.get(role, BOX_COLOURS[KIND_NAMES[kind]])
        add_boxes(bpy, f"{role} {k}", box[None], colour, room)
    for i, f in enumerate(np.linspace(0, seq.frames - 1, frames).astype(int)):
        shade = 0.85 - 0.6 * i / max(frames - 1, 1)
        _sticks(bpy, f"body {f}", joints[f], (0.95, shade, 0.3 * shade), room)
    span = float(np.ptp(joints[..., :2].reshape(-1, 2), 0).max())
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(cam)
    distance = 2.2 + 1.1 * span
    cam.location = tuple(np.r_[centre[:2] + toward * distance, 1.2 + 0.9 * distance])
    cam.data.lens = 24
    _aim_camera(cam, centre)
    scene.camera = cam
    configure_workbench(scene, resolution)
    scene.display.shading.show_shadows = True
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    return {r: fit.supports.count(r) for r in ROLE_COLOURS}


def render_fitted_scenes(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", required=True, help="the CMU clips (with INDEX.md)")
    ap.add_argument("--out", default="docs/fitted_scenes.png")
    a = ap.parse_args(argv)
    import bpy
    from PIL import Image

    doc = cmu_data.read_split()
    panels = []
    with tempfile.TemporaryDirectory() as tmp:
        for clip in CLIPS:
            seq = cmu_data.load_clip(a.root, clip, doc["clips"][clip])
            path = Path(tmp) / f"{clip}.png"
            print(clip, doc["clips"][clip]["description"], render_panel(bpy, seq, path))
            panels.append(Image.open(path).convert("RGB"))
        sheet = Image.new("RGB", (sum(p.width for p in panels), max(p.height for p in panels)), "white")
        x = 0
        for p in panels:
            sheet.paste(p, (x, 0))
            x += p.width
        sheet.quantize(colors=192).save(a.out, optimize=True)
    print(f"wrote {a.out} ({Path(a.out).stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(render_fitted_scenes())
