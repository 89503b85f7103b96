"""The batch command (contact_forecast_addon/batch.py) run as pipelines run it, for the tests under
tests/contact_forecast_addon/cli/: a script under the bpy module, one worker process per file.
Scenes are built and outputs read back in the test process's Blender."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import blender_env
import blender_scenes as bs
from blender_env import REPO_ROOT

BATCH = REPO_ROOT / "contact_forecast_addon" / "batch.py"


@dataclass
class BatchRun:
    code: int
    reports: dict           # input file name → its JSON line
    summary: dict
    stderr: str


def run_batch(*args, cwd=None, script=BATCH, user_folder=None) -> BatchRun:
    """Run the batch script with `args`; stdout must hold its JSON lines and nothing else."""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    if user_folder is not None:
        blender_env.isolate_user_resources(user_folder, env)
    proc = subprocess.run([sys.executable, str(script), *map(str, args)], capture_output=True, text=True,
                          env=env, cwd=cwd, timeout=900)
    lines = [json.loads(line) for line in proc.stdout.splitlines()]      # stdout holds JSON lines only
    reports = {Path(line["input"]).name: line for line in lines if "input" in line}
    summaries = [line["summary"] for line in lines if "summary" in line]
    assert len(summaries) == (0 if proc.returncode == 2 else 1), proc.stdout + proc.stderr
    assert len(reports) + len(summaries) == len(lines)
    return BatchRun(proc.returncode, reports, summaries[0] if summaries else {}, proc.stderr)


def save_scene(bpy, path: Path, rigs=(("Hero", None),), frame=60, camera=True, floor=True, speed=1.2):
    """A 30 fps file with walking rigs (name, bone names), a floor and a camera, at `frame`."""
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 30, 1.0
    scene.frame_start, scene.frame_end = 1, 200
    for i, (name, names) in enumerate(rigs):
        rig = bs.build_rig(bpy, name=name, names=names)
        rig.location.x = 2.0 * i
        bs.key_walk(bpy, rig, names=names, speed=speed)
    if floor:
        bs.add_floor(bpy)
    if camera:
        cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
        scene.collection.objects.link(cam)
        cam.location, cam.rotation_euler = (0.0, -7.0, 1.5), (1.45, 0.0, 0.0)
        scene.camera = cam
    scene.frame_set(frame)
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    return path


def saved_keys(bpy, path: Path) -> dict:
    """Every action's F-curves in a saved file (keys, handles, interpolation), and under "shown" the
    names of the actions its armatures show."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    try:
        keys = {action.name: bs.fcurve_snapshot(bpy, action) for action in bpy.data.actions}
        keys["shown"] = {obj.name: obj.animation_data.action.name for obj in bpy.data.objects
                         if obj.type == 'ARMATURE' and obj.animation_data and obj.animation_data.action}
        return keys
    finally:
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)


def saved_objects(bpy, path: Path) -> set:
    """The names of every object in a saved file."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    try:
        return {obj.name for obj in bpy.data.objects}
    finally:
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)


def last_key(curves: dict) -> float:
    return max(max(curve["co"][0::2]) for curve in curves.values())
