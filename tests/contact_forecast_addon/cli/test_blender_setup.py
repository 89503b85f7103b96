"""The Blender a batch run uses (contact_forecast_addon/cli/blender_setup.py): private user folders, and
without --extension the Contact Forecast installed in that Blender."""
from __future__ import annotations

import os
import subprocess
import sys

from batch_runs import run_batch
from contact_forecast_addon.cli.blender_setup import isolate_user_resources


def test_isolated_user_folders_drop_the_overrides_that_would_win(tmp_path):
    env = {"BLENDER_USER_CONFIG": "/home/me/config", "BLENDER_USER_EXTENSIONS": "/home/me/ext", "HOME": "/home/me"}

    isolate_user_resources(tmp_path / "user", env)

    assert env == {"BLENDER_USER_RESOURCES": str(tmp_path / "user"), "HOME": "/home/me"}


def test_without_extension_the_batch_uses_the_contact_forecast_installed_in_blender(shots, extension_zip):
    root, files, common = shots
    user = root / "blender_user"
    env = dict(os.environ)
    isolate_user_resources(user, env)
    subprocess.run([sys.executable, "-c", f"import bpy; bpy.ops.extensions.package_install_files("
                    f"filepath={str(extension_zip)!r}, repo='user_default', enable_on_install=True)"],
                   env=env, check=True, capture_output=True, timeout=300)
    installed = user / "extensions" / "user_default" / "contact_forecast" / "contact_forecast_addon" / "batch.py"
    installed_common = common[2:]          # no --extension

    run = run_batch(files["walk"], "--out", root / "installed", *installed_common, script=installed,
                    user_folder=user)

    assert run.code == 0, run.reports
    assert run.reports["walk.blend"]["frames_keyed"] == 60 and (root / "installed" / "walk.blend").is_file()
