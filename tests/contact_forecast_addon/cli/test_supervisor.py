"""The batch's supervisor (contact_forecast_addon/cli/supervisor.py): one worker process per file, so a
corrupt file, a timeout or a missing extension fails only what it must; --jobs; the report lines and
the exit code."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from batch_runs import run_batch
from blender_env import REPO_ROOT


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


def test_a_file_past_its_timeout_is_stopped_and_reported(shots):
    root, files, common = shots
    run = run_batch(files["walk"], "--out", root / "late", "--timeout", "0.2", *common)

    assert run.code == 1
    error = run.reports["walk.blend"]["error"]
    assert "walk.blend" in error and "--timeout" in error
    assert not (root / "late" / "walk.blend").exists()


def test_a_setup_problem_fails_the_first_file_and_the_rest_are_not_started(shots, tmp_path):
    root, files, common = shots
    run = run_batch(files["walk"], files["mixamo"], "--out", tmp_path, *common[2:], user_folder=tmp_path / "user")

    assert run.code == 1 and run.summary["failed"] == 2
    first, second = run.reports["walk.blend"]["error"], run.reports["mixamo.blend"]["error"]
    assert "not installed" in first and "--extension" in first and "Install from Disk" in first
    assert second.startswith(f"{files['mixamo']}: not processed, because") and "not installed" in second


def test_python_m_contact_forecast_addon_cli_runs_the_batch_command():
    proc = subprocess.run([sys.executable, "-m", "contact_forecast_addon.cli", "--help"], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=60)

    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage: contact_forecast batch") and "--forecast-frames" in proc.stdout
