"""What the add-on knows about itself and its environment: version, PyTorch, model skeletons.

Plain Python (no bpy), so panels, preferences and operators share one answer, and tests call it directly.
Nothing here imports torch: `find_spec` only looks for it, and the model is imported on first use.
"""
from __future__ import annotations

import functools
import importlib.util
import os
import tomllib

# The extension root: the folder holding blender_manifest.toml, one level above this package.
_EXTENSION_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@functools.cache
def addon_version() -> str:
    """The version string of blender_manifest.toml, the one place the version is written."""
    with open(os.path.join(_EXTENSION_DIR, "blender_manifest.toml"), "rb") as fh:
        return tomllib.load(fh)["version"]


@functools.cache
def torch_available() -> bool:
    """True when PyTorch can be imported in Blender's Python (checked without importing it)."""
    return importlib.util.find_spec("torch") is not None


def torch_status() -> str:
    """One line for the UI: whether the forecast can run, and what to do when it cannot."""
    if torch_available():
        return "PyTorch: available"
    return "PyTorch: not found (install the build of this extension that bundles it)"


@functools.cache
def known_skeleton_names() -> tuple[str, ...]:
    """Names of the model skeletons, read from the model package bundled in this extension.

    Raises ImportError when the model cannot be imported (it needs torch and numpy).
    """
    from ..model.skeleton import SKELETONS  # lazy: the model imports torch

    return tuple(SKELETONS)
