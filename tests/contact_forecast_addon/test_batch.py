"""contact_forecast_addon/batch.py: the batch command's script path, which pipelines call, still runs."""
from __future__ import annotations

import subprocess
import sys

from blender_env import REPO_ROOT

BATCH = REPO_ROOT / "contact_forecast_addon" / "batch.py"


def test_the_batch_script_path_shows_its_help_from_any_folder(tmp_path):
    proc = subprocess.run([sys.executable, str(BATCH), "--help"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=60)

    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage: contact_forecast batch") and "--extension ZIP" in proc.stdout


def test_the_batch_script_path_exits_2_on_a_usage_error(tmp_path):
    proc = subprocess.run([sys.executable, str(BATCH), "missing.blend"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=60)

    assert proc.returncode == 2 and proc.stdout == ""
    assert "missing.blend: no such file or folder" in proc.stderr
