"""What the add-on knows about itself and its environment: version, PyTorch, model skeletons.

Plain Python (no bpy), so panels, preferences and operators share one answer, and tests call it directly.
Nothing here imports torch: `find_spec` and the installed distribution's metadata only look for it, and
the model is imported on first use.
"""
from __future__ import annotations

import functools
import importlib.metadata
import importlib.util
import os
import re
import tomllib

# The extension root: the folder holding blender_manifest.toml, two levels above this file's package.
_EXTENSION_DIR = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MIN_TORCH = (2, 1)          # as pyproject.toml's torch>=2.1


@functools.cache
def addon_version() -> str:
    """The version string of blender_manifest.toml, the one place the version is written."""
    with open(os.path.join(_EXTENSION_DIR, "blender_manifest.toml"), "rb") as fh:
        return tomllib.load(fh)["version"]


@functools.cache
def torch_available() -> bool:
    """True when PyTorch can be imported in Blender's Python (checked without importing it)."""
    return importlib.util.find_spec("torch") is not None


@functools.cache
def torch_version() -> str | None:
    """The installed torch distribution's version (e.g. "2.13.0+cpu"), read without importing torch."""
    if not torch_available():
        return None
    try:
        return importlib.metadata.version("torch")
    except importlib.metadata.PackageNotFoundError:
        return None


def torch_location() -> str | None:
    spec = importlib.util.find_spec("torch") if torch_available() else None
    return None if spec is None or not spec.origin else os.path.dirname(os.path.dirname(spec.origin))


def refresh() -> None:
    """Forget cached answers (after PyTorch was installed)."""
    importlib.invalidate_caches()
    torch_available.cache_clear()
    torch_version.cache_clear()


def torch_version_problem() -> str | None:
    """Why the PyTorch found cannot be used (None when it can). Extension wheels share one folder,
    so another extension may have brought an older torch."""
    version = torch_version()
    if version is None:
        return None
    m = re.match(r"(\d+)\.(\d+)", version)
    if m and (int(m.group(1)), int(m.group(2))) < MIN_TORCH:
        return (f"PyTorch {version} was found (at {torch_location()}), but Contact Forecast needs "
                f"{MIN_TORCH[0]}.{MIN_TORCH[1]} or newer: install a newer one in the add-on's preferences")
    return None


def torch_missing_message(backend: str = "torch", device: str = "auto") -> str:
    """Why a forecast that asked for PyTorch cannot run, and the two ways out."""
    asked = f"the {device.upper()} device" if device in ("cuda", "mps") else "the PyTorch backend"
    return (f"{asked[0].upper() + asked[1:]} was chosen, but PyTorch is not installed in Blender's Python: "
            "choose Backend Auto (the built-in numpy engine needs nothing else) in Preferences › Add-ons › "
            "Contact Forecast, or use Install PyTorch there (offline: choose a torch wheel file or folder)")


def torch_status() -> str:
    """One line for the UI: which engines can run the forecast."""
    if torch_available():
        version = torch_version()
        return f"PyTorch {version}: available (numpy engine built in)" if version else \
            "PyTorch: available (numpy engine built in)"
    return "Forecast engine: numpy (built in); PyTorch not installed (optional, for a GPU)"


@functools.cache
def known_skeleton_names() -> tuple[str, ...]:
    """Names of the model skeletons, read from the model package bundled in this extension.

    Raises ImportError when the model cannot be imported (it needs numpy).
    """
    from ...model.skeleton import SKELETONS  # lazy: the model is imported on first use

    return tuple(SKELETONS)
