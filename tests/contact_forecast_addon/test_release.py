"""What a user installs: the zip `make extension` builds, and the changelog that describes it."""
from __future__ import annotations

import re
import subprocess
import sys
import zipfile

import pytest

from blender_env import REPO_ROOT, bpy_installed, manifest, validate_extension

needs_cli = pytest.mark.skipif(not bpy_installed(), reason="Blender's extension CLI ships in the bpy module")


def test_the_changelog_starts_with_the_manifest_version():
    text = (REPO_ROOT / "CHANGELOG.md").read_text()
    versions = re.findall(r"^## \[(\d+\.\d+\.\d+)\]", text, re.MULTILINE)
    assert versions and versions[0] == manifest()["version"]
    assert "### Added" in text


@needs_cli
def test_the_extension_build_writes_a_valid_versioned_zip_with_the_batch_command(tmp_path):
    # the command `make extension` runs, into another folder
    proc = subprocess.run([sys.executable, str(REPO_ROOT / "tests" / "build_extension.py"),
                           "--output-dir", str(tmp_path)], capture_output=True, text=True, timeout=300)

    assert proc.returncode == 0, proc.stderr
    data = manifest()
    zip_path = tmp_path / f"{data['id']}-{data['version']}.zip"
    assert proc.stdout.strip() == str(zip_path)
    assert "Success" in validate_extension(zip_path)
    names = zipfile.ZipFile(zip_path).namelist()
    assert {"contact_forecast_addon/batch.py", "CHANGELOG.md", "LICENSE"} <= set(names)
    assert not [n for n in names if n.startswith("tests/")]      # the build script itself stays out


@needs_cli
def test_the_extension_build_explains_a_broken_manifest(tmp_path):
    source = tmp_path / "source"
    source.mkdir()
    (source / "__init__.py").write_text("")
    (source / "blender_manifest.toml").write_text(
        (REPO_ROOT / "blender_manifest.toml").read_text().replace('type = "add-on"', 'type = "gadget"'))

    proc = subprocess.run([sys.executable, str(REPO_ROOT / "tests" / "build_extension.py"),
                           "--source-dir", str(source), "--output-dir", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=300)

    assert proc.returncode == 1
    assert "build_extension: blender_ext.py build" in proc.stderr and "type" in proc.stderr
