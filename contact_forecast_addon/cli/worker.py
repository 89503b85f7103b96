"""The batch's worker: one file, inside Blender (the bpy module or `blender -b`).

It reads its job (JSON, written by supervisor.py), loads the add-on's API, opens the file, forecasts
one armature with `contact_forecast.forecast`, saves a copy with relative paths remapped, optionally
renders PNG frames, and writes its result (JSON) for the supervisor.
"""
from __future__ import annotations

import json
import os
import time
import traceback

from .arguments import engine_identifier
from .blender_setup import blender_message, load_api
from .problems import FileProblem, SetupProblem


def run_worker(job_path: str) -> int:
    """Process the job in `job_path` and write its result; the exit code says only whether that was written."""
    with open(job_path) as fh:
        job = json.load(fh)
    result = {"status": "failed", "timings": {}}
    start = time.perf_counter()
    try:
        _process(job, result)
        result["status"] = "ok"
    except SetupProblem as e:
        result["error"] = f"{job['name']}: {e}"
        result["setup_problem"] = str(e)        # the batch stops starting files: each would fail alike
    except FileProblem as e:
        result["error"] = str(e)
    except Exception as e:           # a bug: the traceback goes to the worker's output (--verbose)
        traceback.print_exc()
        result["error"] = (f"{job['name']}: unexpected {type(e).__name__}: {e} (run with --verbose for the "
                           f"traceback, and please report it)")
    result["timings"]["worker"] = round(time.perf_counter() - start, 4)
    with open(job["result"], "w") as fh:
        json.dump(result, fh)
    return 0


def _process(job: dict, result: dict) -> None:
    timings, name = result["timings"], job["name"]

    def lap(step, since):
        timings[step] = round(time.perf_counter() - since, 4)
        return time.perf_counter()

    t = time.perf_counter()
    import bpy

    api = load_api(bpy, job["extension"])
    t = lap("startup", t)
    _open_file(bpy, job["input"], name)
    t = lap("open", t)
    scene = bpy.context.scene
    if job["render"] and scene.camera is None:
        raise FileProblem(f"{name}: scene {scene.name!r} has no camera to render from: set Scene › Camera in the "
                          f"file, or run without --render")
    try:
        armature = job["armature"] or _find_armature(bpy, api, job["settings"].get("joint_map", "AUTO"), name)
        forecast = api.forecast(bpy.context, armature, job["frame"], settings=api.ForecastSettings(**job["settings"]))
    except api.ForecastError as e:
        raise FileProblem(f"{name}: {e}") from None
    t = lap("forecast", t)
    result.update(armature=forecast.armature, frame=forecast.frame, frames_keyed=len(forecast.frames),
                  contacts_found=forecast.contacts_found, warnings=list(forecast.warnings),
                  forecast_steps={k: [round(float(x), 4) for x in v] if isinstance(v, list) else round(float(v), 4)
                                  for k, v in forecast.timings.items()})
    targets = _render_targets(job, forecast)
    if not job["overwrite"]:            # checked again here: the batch's own check ran before the forecast
        paths = [(job["output_name"], job["output"])] + [(shown, path) for shown, path, _ in targets]
        existing = [shown for shown, path in paths if os.path.exists(path)]
        if existing:
            more = f" (and {len(existing) - 1} more)" if len(existing) > 1 else ""
            raise FileProblem(f"{name}: {existing[0]}{more} exists already: pass --overwrite to replace it, "
                              f"or choose another --out")
    _save_copy(bpy, job["output"], name)
    result["output"] = job["output_name"]
    t = lap("save", t)
    if job["render"]:
        result["renders"] = []
        _render(bpy, job, targets, result["renders"])
        lap("render", t)


def _open_file(bpy, path: str, name: str) -> None:
    try:
        bpy.ops.wm.open_mainfile(filepath=path, load_ui=False)
    except RuntimeError as e:
        major_minor = ".".join(str(v) for v in bpy.app.version[:2])
        raise FileProblem(f"{name}: Blender {bpy.app.version_string} cannot open it ({blender_message(e)}). "
                          f"Check that it is a complete .blend file, saved by Blender {major_minor} or older") from None


def _find_armature(bpy, api, joint_map: str, name: str):
    """The one armature of the scene that the joint map fits."""
    scene = bpy.context.scene
    armatures = [obj for obj in scene.objects if obj.type == 'ARMATURE']
    if not armatures:
        raise FileProblem(f"{name}: scene {scene.name!r} has no armature to forecast: add the character's rig, "
                          f"or choose another file")
    fitting, reasons = [], []
    for obj in armatures:
        try:
            api.resolve_joint_map(obj, joint_map)
        except api.ForecastError as e:
            reasons.append(str(e))
        else:
            fitting.append(obj)
    if len(fitting) == 1:
        return fitting[0]
    if fitting:
        names = ", ".join(repr(obj.name) for obj in fitting)
        raise FileProblem(f"{name}: several armatures fit a joint map ({names}): choose one with --armature NAME")
    raise FileProblem(f"{name}: no armature in scene {scene.name!r} fits a joint map. {' '.join(reasons)} "
                      f"Pass --joint-map with a JSON file that names the rig's bones, and --armature NAME")


def _render_targets(job: dict, forecast) -> list:
    """(shown path, absolute path, frame) of every PNG to render: <output stem>_frames/<frame>.png."""
    if not job["render"]:
        return []
    spec = job["render"]["frames"]
    if "forecast_step" in spec:
        frames = [int(round(f)) for f in forecast.frames[::spec["forecast_step"]]]
    else:
        frames = spec["frames"]
    folder_shown = os.path.splitext(job["output_name"])[0] + "_frames"
    folder = os.path.splitext(job["output"])[0] + "_frames"
    return [(os.path.join(folder_shown, f"{f:04d}.png"), os.path.join(folder, f"{f:04d}.png"), f) for f in frames]


def _save_copy(bpy, path: str, name: str) -> None:
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        bpy.ops.wm.save_as_mainfile(filepath=path, copy=True, relative_remap=True)
    except (RuntimeError, OSError) as e:
        raise FileProblem(f"{name}: saving {path} failed ({blender_message(e)}): check that the folder is "
                          f"writable and has space") from None


def _render(bpy, job: dict, targets: list, written: list) -> None:
    """Render the targets with the job's engine, resolution and samples; `written` grows as PNGs appear."""
    name, render = job["name"], job["render"]
    scene = bpy.context.scene
    engine = render["engine"]
    scene.render.engine = engine_identifier(engine, bpy.app.version)
    if engine == "CYCLES":
        scene.cycles.device = 'CPU'
    if render["samples"]:
        if engine == "CYCLES":
            scene.cycles.samples = render["samples"]
        elif engine == "EEVEE":
            scene.eevee.taa_render_samples = render["samples"]
    if render["resolution"]:
        scene.render.resolution_x, scene.render.resolution_y = render["resolution"]
        scene.render.resolution_percentage = 100
    scene.render.threads_mode = 'FIXED'
    scene.render.threads = job["threads"]
    scene.render.image_settings.file_format = 'PNG'
    for shown, path, frame in targets:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        scene.frame_set(frame)
        scene.render.filepath = path
        try:
            bpy.ops.render.render(write_still=True)
        except RuntimeError as e:
            raise FileProblem(f"{name}: rendering frame {frame} with {engine} failed ({blender_message(e)}); "
                              f"the forecast was saved as {job['output_name']}") from None
        if not os.path.isfile(path):
            raise FileProblem(f"{name}: rendering frame {frame} with {engine} wrote no {shown}; the forecast was "
                              f"saved as {job['output_name']}")
        written.append(shown)
