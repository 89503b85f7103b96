"""The add-on's bpy-free modules (joint maps, retargeting, sampling math), imported from the working
tree the way Blender imports them: as a subpackage of the extension package, so their relative
imports (`from ..model.skeleton import ...`) resolve. For the pure-numpy tests; bpy tests use the
installed extension instead (the `blender` fixture)."""
from __future__ import annotations

import importlib
import importlib.util
import sys

from blender_env import REPO_ROOT

PACKAGE = "contact_forecast_source"


def addon_module(name: str):
    """e.g. addon_module("retarget") → the working tree's contact_forecast_addon/retarget.py."""
    if PACKAGE not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            PACKAGE, REPO_ROOT / "__init__.py", submodule_search_locations=[str(REPO_ROOT)])
        module = importlib.util.module_from_spec(spec)
        sys.modules[PACKAGE] = module
        spec.loader.exec_module(module)
    return importlib.import_module(f"{PACKAGE}.contact_forecast_addon.{name}")
