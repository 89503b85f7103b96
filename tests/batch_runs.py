"""The batch command (contact_forecast_addon/batch.py) run as pipelines run it: a script under the bpy
module, one worker process per file, the built extension installed with --extension. Scenes are
built and outputs read back in this process's Blender."""
from __future__ import annotations

import importlib.util
import json
import os
import struct
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import blender_env
import blender_scenes as bs
from blender_env import REPO_ROOT

BATCH = REPO_ROOT / "contact_forecast_addon" / "batch.py"


def batch_module():
    """batch.py imported from its file, as it runs: a plain script (no bpy needed)."""
    spec = importlib.util.spec_from_file_location("contact_forecast_batch", BATCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@dataclass
class BatchRun:
    code: int
    reports: dict           # input file name → its JSON line
    summary: dict
    stderr: str


def run_batch(*args, cwd=None, script=BATCH, user_folder=None) -> BatchRun:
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


@pytest.fixture(scope="module")
def shots(blender, extension_zip, tmp_path_factory):
    """Input files and the options every run shares (the built extension, small random weights, 1 thread)."""
    bpy = blender.bpy
    root = tmp_path_factory.mktemp("batch")
    contact, motion = bs.write_checkpoints(root, num_points=256)
    folder = root / "shots"
    folder.mkdir()
    files = {
        "walk": save_scene(bpy, folder / "walk.blend"),
        "mixamo": save_scene(bpy, folder / "mixamo.blend", rigs=(("Runner", bs.mixamo_names()),), frame=75,
                             speed=1.5),
    }
    files["corrupt"] = folder / "corrupt.blend"
    files["corrupt"].write_bytes(b"BLENDER-v405" + bytes(range(256)) * 8)      # a header, then garbage
    others = root / "others"
    others.mkdir()
    files["empty"] = save_scene(bpy, others / "empty.blend", rigs=())
    files["two_rigs"] = save_scene(bpy, others / "two_rigs.blend", rigs=(("Hero", None), ("Twin", None)))
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    common = ["--extension", extension_zip, "--contact-weights", contact, "--motion-weights", motion,
              "--threads", "1"]
    return root, files, common


@pytest.fixture(scope="module")
def serial_run(shots):
    root, files, common = shots
    return run_batch(root / "shots" / "*.blend", "--out", root / "serial", *common)


@pytest.fixture(scope="module")
def parallel_run(shots):
    root, files, common = shots
    return run_batch(root / "shots" / "*.blend", "--out", root / "parallel", "--jobs", "2", *common)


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


def last_key(curves: dict) -> float:
    return max(max(curve["co"][0::2]) for curve in curves.values())


# -- behaviour ------------------------------------------------------------------------------------------------

def test_three_files_one_corrupt_forecasts_two_reports_one_and_exits_1(shots, serial_run):
    root, files, _ = shots
    run = serial_run

    assert run.code == 1
    assert run.summary["files"] == 3 and run.summary["ok"] == 2 and run.summary["failed"] == 1
    walk, mixamo, corrupt = run.reports["walk.blend"], run.reports["mixamo.blend"], run.reports["corrupt.blend"]
    for report, armature, frame in ((walk, "Hero", 60), (mixamo, "Runner", 75)):
        assert report["status"] == "ok" and report["error"] is None
        assert (report["armature"], report["frame"], report["frames_keyed"]) == (armature, frame, 60)
        assert isinstance(report["contacts_found"], int) and report["contacts_found"] >= 0
        assert Path(report["output"]).is_file() and Path(report["output"]).parent == root / "serial"
        assert {"startup", "open", "forecast", "save", "total"} <= set(report["timings"])
        assert report["renders"] == []
    assert corrupt["status"] == "failed" and corrupt["output"] is None
    assert "corrupt.blend" in corrupt["error"] and "cannot open it" in corrupt["error"]
    assert not (root / "serial" / "corrupt.blend").exists()
    assert "corrupt.blend" in run.stderr


def test_the_saved_copy_holds_the_forecast_and_the_input_is_untouched(blender, shots, serial_run):
    root, files, _ = shots
    keys = saved_keys(blender.bpy, root / "serial" / "walk.blend")
    source = saved_keys(blender.bpy, files["walk"])

    shown, own = keys["shown"]["Hero"], source["shown"]["Hero"]
    assert shown != own                                               # the rig shows the forecast action
    assert last_key(keys[shown]) == 120 and last_key(source[own]) == 119
    assert keys[own] == source[own]                                  # the user's action is unchanged


def saved_objects(bpy, path: Path) -> set:
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    try:
        return {obj.name for obj in bpy.data.objects}
    finally:
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)


def test_contact_empties_and_the_preview_are_made_unless_switched_off(blender, shots, serial_run):
    root, files, common = shots
    bpy = blender.bpy
    source = saved_objects(bpy, files["walk"])
    run = run_batch(files["walk"], "--out", root / "bare", "--no-contact-empties", "--no-contact-preview", *common)

    assert run.code == 0, run.reports
    assert saved_objects(bpy, root / "serial" / "walk.blend") > source
    assert saved_objects(bpy, root / "bare" / "walk.blend") == source


def test_the_same_input_and_seed_give_identical_keys(blender, shots, serial_run, parallel_run):
    root, files, common = shots
    bpy = blender.bpy
    first = saved_keys(bpy, root / "serial" / "walk.blend")
    again = saved_keys(bpy, root / "parallel" / "walk.blend")
    reseeded_run = run_batch(files["walk"], "--out", root / "seed1", "--seed", "1", *common)
    reseeded = saved_keys(bpy, root / "seed1" / "walk.blend")

    assert reseeded_run.code == 0
    assert first == again
    assert first != reseeded           # the comparison sees a different forecast


def test_jobs_2_reports_the_same_results_as_jobs_1(serial_run, parallel_run):
    def results(run):
        return {name: {k: (Path(v).name if k == "output" and v else v) for k, v in report.items()
                       if k not in ("timings", "forecast_steps")}
                for name, report in run.reports.items()}

    assert parallel_run.code == serial_run.code == 1
    assert results(parallel_run) == results(serial_run)
    assert parallel_run.summary["ok"] == 2


def test_an_existing_output_is_never_overwritten_without_overwrite(shots):
    root, files, common = shots
    out = root / "existing"
    out.mkdir()
    (out / "walk.blend").write_bytes(b"an earlier result")

    refused = run_batch(files["walk"], "--out", out, *common)

    assert refused.code == 1
    report = refused.reports["walk.blend"]
    assert report["status"] == "failed" and "--overwrite" in report["error"] and "exists" in report["error"]
    assert (out / "walk.blend").read_bytes() == b"an earlier result"

    replaced = run_batch(files["walk"], "--out", out, "--overwrite", *common)

    assert replaced.code == 0 and replaced.reports["walk.blend"]["status"] == "ok"
    assert (out / "walk.blend").read_bytes() != b"an earlier result"


def test_a_tiny_workbench_render_writes_pngs(blender, shots):
    root, files, common = shots
    run = run_batch(files["walk"], "--out", root / "rendered" / "{stem}_preview.blend", "--armature", "Hero",
                    "--render", "--engine", "workbench", "--resolution", "48x32", "--frames", "forecast:30",
                    *common)

    assert run.code == 0, run.reports
    report = run.reports["walk.blend"]
    frames = root / "rendered" / "walk_preview_frames"
    assert report["renders"] == [str(frames / "0061.png"), str(frames / "0091.png")]
    assert "render" in report["timings"]
    bpy = blender.bpy
    for path in report["renders"]:
        data = Path(path).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        assert struct.unpack(">II", data[16:24]) == (48, 32)
        image = bpy.data.images.load(path)
        pixels = np.empty(48 * 32 * 4, np.float32)
        image.pixels.foreach_get(pixels)
        bpy.data.images.remove(image)
        assert pixels.reshape(-1, 4)[:, :3].std(axis=0).max() > 0.01            # not a blank frame


def test_files_without_one_armature_to_forecast_fail_with_what_to_do(shots):
    root, files, common = shots
    run = run_batch(root / "others", "--out", root / "others_out", *common)

    assert run.code == 1 and run.summary["failed"] == 2
    assert "has no armature" in run.reports["empty.blend"]["error"]
    several = run.reports["two_rigs.blend"]["error"]
    assert "'Hero', 'Twin'" in several and "--armature" in several


def test_a_file_past_its_timeout_is_stopped_and_reported(shots):
    root, files, common = shots
    run = run_batch(files["walk"], "--out", root / "late", "--timeout", "0.2", *common)

    assert run.code == 1
    error = run.reports["walk.blend"]["error"]
    assert "walk.blend" in error and "--timeout" in error
    assert not (root / "late" / "walk.blend").exists()


def test_without_extension_the_batch_uses_the_contact_forecast_installed_in_blender(shots, extension_zip):
    root, files, common = shots
    user = root / "blender_user"
    env = dict(os.environ)
    blender_env.isolate_user_resources(user, env)
    subprocess.run([sys.executable, "-c", f"import bpy; bpy.ops.extensions.package_install_files("
                    f"filepath={str(extension_zip)!r}, repo='user_default', enable_on_install=True)"],
                   env=env, check=True, capture_output=True, timeout=300)
    installed = user / "extensions" / "user_default" / "contact_forecast" / "contact_forecast_addon" / "batch.py"
    installed_common = common[2:]          # no --extension

    run = run_batch(files["walk"], "--out", root / "installed", *installed_common, script=installed,
                    user_folder=user)

    assert run.code == 0, run.reports
    assert run.reports["walk.blend"]["frames_keyed"] == 60 and (root / "installed" / "walk.blend").is_file()


def test_without_an_installed_extension_every_file_fails_with_how_to_install_it(shots, tmp_path):
    root, files, common = shots
    run = run_batch(files["walk"], files["mixamo"], "--out", tmp_path, *common[2:], user_folder=tmp_path / "user")

    assert run.code == 1 and run.summary["failed"] == 2
    first, second = run.reports["walk.blend"]["error"], run.reports["mixamo.blend"]["error"]
    assert "not installed" in first and "--extension" in first and "Install from Disk" in first
    assert second.startswith(f"{files['mixamo']}: not processed, because") and "not installed" in second


@pytest.mark.parametrize("args, message", [
    (["nothing/*.blend"], "matched no .blend files"),
    (["missing.blend"], "no such file"),
    (["shots/walk.blend", "--render", "--engine", "OPENGL"], "unknown render engine"),
    (["shots/walk.blend", "--engine", "CYCLES"], "only apply with --render"),
    (["shots/walk.blend", "--render", "--frames", "90-60"], "low to high"),
    (["shots/walk.blend", "--jobs", "0"], "must be a positive number"),
    (["shots/*.blend", "--out", "one.blend"], "names one file"),
    (["shots/walk.blend", "--out", "{dir}/{stem}.blend"], "never writes over its inputs"),
    (["shots/walk.blend", "--extension", "missing.zip"], "--extension missing.zip: no such file"),
    (["shots/walk.blend", "--bogus"], "unrecognized arguments: --bogus"),
])
def test_usage_errors_exit_2_before_any_file_is_touched(shots, args, message):
    root, _, _ = shots
    run = run_batch(*args, cwd=root)

    assert run.code == 2
    assert run.reports == {}
    assert message in run.stderr


# -- the pure parts -----------------------------------------------------------------------------------------------

def test_eevee_maps_to_the_identifier_of_each_blender_version(blender, blender_scene):
    batch = batch_module()
    assert [batch.engine_name(n) for n in ("eevee", "BLENDER_EEVEE_NEXT", "Workbench", "cycles")] == [
        "EEVEE", "EEVEE", "WORKBENCH", "CYCLES"]
    assert batch.engine_identifier("EEVEE", (4, 2, 0)) == batch.engine_identifier("EEVEE", (4, 5, 4)) == \
        "BLENDER_EEVEE_NEXT"
    assert batch.engine_identifier("EEVEE", (5, 0, 1)) == "BLENDER_EEVEE"
    bpy = blender.bpy
    for engine in batch.ENGINES:        # the running Blender accepts each identifier
        blender_scene.render.engine = batch.engine_identifier(engine, bpy.app.version)
        assert blender_scene.render.engine == batch.engine_identifier(engine, bpy.app.version)


def test_render_frames_are_forecast_steps_or_scene_frame_ranges():
    batch = batch_module()
    assert batch.frame_spec("forecast") == {"forecast_step": 1}
    assert batch.frame_spec("FORECAST:10") == {"forecast_step": 10}
    assert batch.frame_spec("61-70:3, 80,61") == {"frames": [61, 64, 67, 70, 80]}
    assert batch.frame_spec("-2-0") == {"frames": [-2, -1, 0]}


def test_outputs_go_to_a_folder_a_pattern_or_next_to_the_input():
    batch = batch_module()
    inputs = [os.path.join("shots", "a.blend"), os.path.join("more", "b.blend")]
    assert batch.plan_outputs(inputs, None) == [os.path.join("shots", "a_forecast.blend"),
                                               os.path.join("more", "b_forecast.blend")]
    assert batch.plan_outputs(inputs, "out") == [os.path.join("out", "a.blend"), os.path.join("out", "b.blend")]
    assert batch.plan_outputs(inputs, "out/{stem}_v2.blend") == [os.path.join("out", "a_v2.blend"),
                                                                os.path.join("out", "b_v2.blend")]
    with pytest.raises(batch.UsageError, match="would both be saved as"):
        batch.plan_outputs([os.path.join("x", "a.blend"), os.path.join("y", "a.blend")], "out")
