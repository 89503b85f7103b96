"""Blender for tests: build the extension with Blender's own CLI (build_extension.py), install it into the bpy module.

Plain helpers (no pytest); the fixtures in conftest.py use them. Two ways to run Blender-side code:
- in the test process (fast, the default for bpy tests): `isolate_user_resources` before `import bpy`,
  then `install_extension` once per session;
- in a fresh process (`run_in_blender`), for what must start from a clean Blender: install and first
  enable, register side effects, batch behaviour, anything that could crash the interpreter.

Run as a script, this file is the child side of `run_in_blender`.
"""
from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import tomllib
import traceback
import zipfile
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import build_extension as _build

if str(_build.REPO_ROOT) not in sys.path:      # run as a script (run_in_blender's child side)
    sys.path.insert(0, str(_build.REPO_ROOT))
# Blender's user folders, isolated the way the batch command isolates its workers'.
from contact_forecast_addon.cli.blender_setup import isolate_user_resources  # noqa: E402

# The build `make extension` runs, shared with the tests.
REPO_ROOT = _build.REPO_ROOT
manifest, build_extension, validate_extension = _build.manifest, _build.build_extension, _build.validate_extension
REPOSITORY = "user_default"  # the user extension repository every Blender has


class RecordingLayout:
    """Stands in for a UILayout (none exists headless): records what a draw() puts on screen."""

    def __init__(self, lines=None):
        self.lines = [] if lines is None else lines
        self.enabled = True

    def label(self, text="", icon='NONE'):
        self.lines.append(text)

    def prop(self, data, name, **_):
        self.lines.append(f"prop {name}")

    def operator(self, idname, text="", **_):
        self.lines.append(idname)
        return _OperatorProperties(self.lines, f"{idname}{f' ({text})' if text else ''}")

    def box(self, **_):
        return RecordingLayout(self.lines)

    row = column = box


class _OperatorProperties:
    """What layout.operator() returns: each property set on it is recorded as "idname (text).name=value"."""

    def __init__(self, lines, label):
        object.__setattr__(self, "_lines", lines)
        object.__setattr__(self, "_label", label)

    def __setattr__(self, name, value):
        self._lines.append(f"{self._label}.{name}={value!r}")


class BlenderError(RuntimeError):
    """Blender's CLI or a Blender process failed; the message carries its output."""


def bpy_installed() -> bool:
    return importlib.util.find_spec("bpy") is not None


def import_bpy():
    """Import bpy, refusing to do so unless the user folders were isolated first."""
    if "bpy" not in sys.modules and not os.environ.get("BLENDER_USER_RESOURCES"):
        raise BlenderError("call isolate_user_resources() before importing bpy, or Blender reads and "
                           "writes the real user preferences and extensions")
    import bpy

    return bpy


def install_extension(bpy, zip_path: Path, repository: str = REPOSITORY) -> str:
    """Install and enable a built extension zip; returns the add-on's module name."""
    result = bpy.ops.extensions.package_install_files(
        filepath=str(zip_path), repo=repository, enable_on_install=True)
    module = f"bl_ext.{repository}.{zip_manifest(zip_path)['id']}"
    if result != {'FINISHED'} or module not in bpy.context.preferences.addons:
        raise BlenderError(f"installing {zip_path} returned {result}; {module} is not enabled")
    return module


@dataclass(frozen=True)
class InstalledAddon:
    """The extension installed in this process's Blender."""
    bpy: ModuleType
    module: str  # bl_ext.user_default.contact_forecast

    @property
    def enabled(self) -> bool:
        return self.module in self.bpy.context.preferences.addons

    @property
    def api(self) -> ModuleType:
        """The installed add-on's Python API (contact_forecast_addon/api.py)."""
        return self.submodule("contact_forecast_addon.api")

    def submodule(self, name: str) -> ModuleType:
        """A module of the installed copy, e.g. submodule("contact_forecast_addon.status")."""
        return importlib.import_module(f"{self.module}.{name}")


def zip_manifest(zip_path: Path) -> dict:
    """The parsed blender_manifest.toml inside a built extension zip."""
    with zipfile.ZipFile(zip_path) as archive:
        return tomllib.loads(archive.read("blender_manifest.toml").decode("utf-8"))


def run_in_blender(code: str, zip_path: Path | None = None, timeout: float = 300) -> dict:
    """Run `code` in a fresh Python process with bpy imported (isolated user folders) and, when
    `zip_path` is given, the extension installed and enabled.

    The code sees `bpy`, `addon_module` (the add-on's module name, or None) and a dict `result` to
    fill with JSON-serialisable values, which is returned. Raises BlenderError with the child's
    output when the code raises or the process dies.
    """
    with tempfile.TemporaryDirectory(prefix="contact-forecast-child-") as tmp:
        tmp = Path(tmp)
        (tmp / "code.py").write_text(code)
        env = dict(os.environ)
        isolate_user_resources(tmp / "blender_user", env)
        args = [sys.executable, __file__, str(tmp / "code.py"), str(tmp / "result.json")]
        if zip_path is not None:
            args.append(str(zip_path))
        proc = subprocess.run(args, env=env, capture_output=True, text=True, timeout=timeout)
        result_path = tmp / "result.json"
        if proc.returncode != 0 or not result_path.exists():
            raise BlenderError(f"the Blender process failed (exit {proc.returncode}):\n"
                               f"{proc.stdout}{proc.stderr}")
        return json.loads(result_path.read_text())


def _child_main(code_path: str, result_path: str, zip_path: str | None = None) -> int:
    # The child is a fresh Blender: the source tree's modules this file imported are not the add-on.
    for name in [m for m in sys.modules if m.split(".")[0] == "contact_forecast_addon"]:
        del sys.modules[name]
    bpy = import_bpy()
    namespace = {"bpy": bpy, "addon_module": None, "result": {}}
    try:
        if zip_path is not None:
            namespace["addon_module"] = install_extension(bpy, Path(zip_path))
        code = Path(code_path).read_text()
        exec(compile(code, "<run_in_blender>", "exec"), namespace)
    except Exception:
        traceback.print_exc()
        return 1
    Path(result_path).write_text(json.dumps(namespace["result"]))
    return 0


if __name__ == "__main__":
    sys.exit(_child_main(*sys.argv[1:]))
