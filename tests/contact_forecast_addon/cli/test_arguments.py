"""The batch command's arguments (contact_forecast_addon/cli/arguments.py): render engines and frames,
where each input's copy goes, the forecast options from the settings table, and usage errors."""
from __future__ import annotations

import os

import pytest

import blender_env
from batch_runs import run_batch
from contact_forecast_addon.cli import arguments
from contact_forecast_addon.cli.problems import UsageError


def test_eevee_maps_to_the_identifier_of_each_blender_version(blender, blender_scene):
    assert [arguments.engine_name(n) for n in ("eevee", "BLENDER_EEVEE_NEXT", "Workbench", "cycles")] == [
        "EEVEE", "EEVEE", "WORKBENCH", "CYCLES"]
    assert arguments.engine_identifier("EEVEE", (4, 2, 0)) == arguments.engine_identifier("EEVEE", (4, 5, 4)) == \
        "BLENDER_EEVEE_NEXT"
    assert arguments.engine_identifier("EEVEE", (5, 0, 1)) == "BLENDER_EEVEE"
    bpy = blender.bpy
    for engine in arguments.ENGINES:        # the running Blender accepts each identifier
        blender_scene.render.engine = arguments.engine_identifier(engine, bpy.app.version)
        assert blender_scene.render.engine == arguments.engine_identifier(engine, bpy.app.version)


def test_render_frames_are_forecast_steps_or_scene_frame_ranges():
    assert arguments.frame_spec("forecast") == {"forecast_step": 1}
    assert arguments.frame_spec("FORECAST:10") == {"forecast_step": 10}
    assert arguments.frame_spec("61-70:3, 80,61") == {"frames": [61, 64, 67, 70, 80]}
    assert arguments.frame_spec("-2-0") == {"frames": [-2, -1, 0]}


def test_outputs_go_to_a_folder_a_pattern_or_next_to_the_input():
    inputs = [os.path.join("shots", "a.blend"), os.path.join("more", "b.blend")]
    assert arguments.plan_outputs(inputs, None) == [os.path.join("shots", "a_forecast.blend"),
                                                    os.path.join("more", "b_forecast.blend")]
    assert arguments.plan_outputs(inputs, "out") == [os.path.join("out", "a.blend"), os.path.join("out", "b.blend")]
    assert arguments.plan_outputs(inputs, "out/{stem}_v2.blend") == [os.path.join("out", "a_v2.blend"),
                                                                     os.path.join("out", "b_v2.blend")]
    with pytest.raises(UsageError, match="would both be saved as"):
        arguments.plan_outputs([os.path.join("x", "a.blend"), os.path.join("y", "a.blend")], "out")


@pytest.fixture
def placeholder_shots(tmp_path, monkeypatch):
    """shots/walk.blend and shots/mixamo.blend under the current folder: the arguments only check that
    inputs exist, so their bytes are never read."""
    (tmp_path / "shots").mkdir()
    for name in ("walk.blend", "mixamo.blend"):
        (tmp_path / "shots" / name).write_bytes(b"BLENDER")
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.skipif(not blender_env.bpy_installed(), reason="the batch refuses a Python without bpy")
def test_forecast_options_come_from_the_settings_table_and_only_those_given_are_passed(placeholder_shots):
    opts = arguments.parse_options(["shots/walk.blend", "--forecast-frames", "30", "--no-contact-empties",
                                    "--device", "CPU", "--contact-distance", "0.25", "--render",
                                    "--frames", "forecast:10"])

    assert opts.settings == {"frames": 30, "contact_empties": False, "device": "cpu", "contact_distance": 0.25}
    assert opts.render_settings["frames"] == {"forecast_step": 10}       # --frames is the render's own
    assert arguments.parse_options(["shots/walk.blend"]).settings == {}  # the API's defaults


@pytest.mark.skipif(not blender_env.bpy_installed(), reason="the batch refuses a Python without bpy")
@pytest.mark.parametrize("args, message", [
    (["nothing/*.blend"], "matched no .blend files"),
    (["missing.blend"], "no such file"),
    (["shots/walk.blend", "--render", "--engine", "OPENGL"], "unknown render engine"),
    (["shots/walk.blend", "--engine", "CYCLES"], "only apply with --render"),
    (["shots/walk.blend", "--frames", "forecast"], "--frames only apply with --render"),
    (["shots/walk.blend", "--render", "--frames", "90-60"], "low to high"),
    (["shots/walk.blend", "--jobs", "0"], "must be a positive, finite number"),
    (["shots/walk.blend", "--timeout", "inf"], "'inf' must be a positive, finite number"),   # before: a traceback
    (["shots/walk.blend", "--timeout", "nan"], "'nan' must be a positive, finite number"),   # and exit 1
    (["shots/walk.blend", "--forecast-frames", "-1"], "--forecast-frames"),
    (["shots/walk.blend", "--contact-weights", "missing.safetensors"], "--contact-weights missing.safetensors: "
                                                                       "no such file"),
    (["shots/*.blend", "--out", "one.blend"], "names one file"),
    (["shots/walk.blend", "--out", "{dir}/{stem}.blend"], "never writes over its inputs"),
    (["shots/walk.blend", "--extension", "missing.zip"], "--extension missing.zip: no such file"),
    (["shots/walk.blend", "--bogus"], "unrecognized arguments: --bogus"),
])
def test_usage_errors_exit_2_before_any_file_is_touched(placeholder_shots, args, message):
    before = sorted(p.name for p in placeholder_shots.rglob("*"))
    run = run_batch(*args, cwd=placeholder_shots)

    assert run.code == 2
    assert run.reports == {}
    assert message in run.stderr
    assert sorted(p.name for p in placeholder_shots.rglob("*")) == before
