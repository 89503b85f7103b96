"""The batch's worker (contact_forecast_addon/cli/worker.py), seen through the files it saves: the
forecast in a copy, the input untouched, the settings passed on, renders, and the armature it picks."""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from batch_runs import last_key, run_batch, saved_keys, saved_objects


def test_the_saved_copy_holds_the_forecast_and_the_input_is_untouched(blender, shots, serial_run):
    root, files, _ = shots
    keys = saved_keys(blender.bpy, root / "serial" / "walk.blend")
    source = saved_keys(blender.bpy, files["walk"])

    shown, own = keys["shown"]["Hero"], source["shown"]["Hero"]
    assert shown != own                                               # the rig shows the forecast action
    assert last_key(keys[shown]) == 120 and last_key(source[own]) == 119
    assert keys[own] == source[own]                                  # the user's action is unchanged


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
