"""The Blender a batch run uses: its private user folders, the extension installed or enabled in it,
and the add-on's API.

Shared by the batch's supervisor and worker, by the developer tools in dev/ and by the tests
(tests/blender_env.py). No bpy at import: the functions that need it take the module.
"""
from __future__ import annotations

import importlib
import os
import sys

from .. import API_MODULE  # the API's alias while the add-on is enabled
from .problems import SetupProblem

EXTENSION_ID = "contact_forecast"       # the manifest's id: the add-on loads as bl_ext.<repository>.contact_forecast
INSTALL_REPOSITORY = "user_default"
# The folder holding blender_manifest.toml: the repository root, or the installed extension's folder.
EXTENSION_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# Overrides that would win over BLENDER_USER_RESOURCES, where --extension installs the add-on.
_USER_PATH_OVERRIDES = ("BLENDER_USER_CONFIG", "BLENDER_USER_SCRIPTS", "BLENDER_USER_DATAFILES",
                        "BLENDER_USER_EXTENSIONS")


def isolate_user_resources(folder, env: dict | None = None) -> None:
    """Point Blender's user folders (preferences, extensions) in `env` (default: os.environ) at
    `folder`, so installing the extension there never touches the user's own Blender. Must be set
    before bpy is imported."""
    env = os.environ if env is None else env
    for name in _USER_PATH_OVERRIDES:
        env.pop(name, None)
    env["BLENDER_USER_RESOURCES"] = os.path.abspath(folder)


def blender_binary() -> str:
    """The Blender executable running this process, or "" under the bpy module (which has none)."""
    bpy = sys.modules.get("bpy")
    return getattr(getattr(bpy, "app", None), "binary_path", "") or ""


def script_arguments() -> list[str]:
    """The batch script's own arguments: under Blender, those after `--`."""
    if blender_binary():
        return sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    return sys.argv[1:]


def blender_message(error: Exception) -> str:
    """An operator's RuntimeError as one sentence ("Error: ..." and the trailing newline dropped)."""
    text = str(error).strip()
    return text[len("Error: "):] if text.startswith("Error: ") else text


def load_api(bpy, extension: str | None):
    """The add-on's API module (`import contact_forecast`), after installing the zip `extension` into
    this process's user folder, or enabling the Contact Forecast installed in this Blender."""
    module = _install_zip(bpy, extension) if extension else _enable_installed(bpy)
    try:
        return importlib.import_module(API_MODULE)
    except ImportError as e:
        raise SetupProblem(f"{module} is enabled, but its API ({API_MODULE}) cannot be imported: {e}") from None


def _install_zip(bpy, zip_path: str) -> str:
    module = f"bl_ext.{INSTALL_REPOSITORY}.{EXTENSION_ID}"
    try:
        bpy.ops.extensions.package_install_files(filepath=zip_path, repo=INSTALL_REPOSITORY, enable_on_install=True)
    except RuntimeError as e:
        raise SetupProblem(f"--extension {zip_path} could not be installed: {blender_message(e)}") from None
    if module not in bpy.context.preferences.addons:
        raise SetupProblem(f"--extension {zip_path} was installed but {module} did not enable: run with --verbose "
                           f"to see Blender's output")
    return module


def _enable_installed(bpy) -> str:
    prefs = bpy.context.preferences
    for addon in prefs.addons:
        if addon.module.startswith("bl_ext.") and addon.module.rsplit(".", 1)[-1] == EXTENSION_ID:
            return addon.module
    here = os.path.realpath(EXTENSION_ROOT)
    found = []
    for repo in prefs.extensions.repos:
        folder = os.path.join(repo.directory, EXTENSION_ID)
        if repo.enabled and os.path.isfile(os.path.join(folder, "blender_manifest.toml")):
            found.append((os.path.realpath(folder) == here, f"bl_ext.{repo.module}.{EXTENSION_ID}"))
    if not found:
        searched = ", ".join(r.directory for r in prefs.extensions.repos if r.enabled)
        raise SetupProblem(
            f"Contact Forecast is not installed in this Blender {bpy.app.version_string} (searched {searched}): "
            f"install it with Edit › Preferences › Get Extensions › Install from Disk, or pass --extension "
            f"with the built zip (make extension writes dist/{EXTENSION_ID}-<version>.zip)")
    module = max(found)[1]          # the installed copy this command belongs to, if it is one
    try:
        bpy.ops.preferences.addon_enable(module=module)
    except RuntimeError as e:
        raise SetupProblem(f"Contact Forecast ({module}) could not be enabled: {blender_message(e)}") from None
    if module not in prefs.addons:
        raise SetupProblem(f"Contact Forecast ({module}) did not enable: run with --verbose to see Blender's output")
    return module
