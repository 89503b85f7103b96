"""The Blender side of Contact Forecast: bpy and mathutils are imported here and nowhere else.

Importing this package needs no bpy (pytest imports the repository root as a package, outside Blender):
the classes are imported when Blender calls register().

While enabled, the Python API is also importable as `contact_forecast` (see api.py), so scripts need
not know the extension's repository module name (bl_ext.<repository>.contact_forecast).
"""
from __future__ import annotations

import sys

# The extension's own module name (bl_ext.<repository>.contact_forecast): preferences are stored under it.
# Computed, not imported, so that this package also imports from a source tree (the batch command, dev/).
ADDON_PACKAGE = __package__.rpartition(".")[0]

API_MODULE = "contact_forecast"


def _packages_folder():
    import bpy

    from .environment.torch_install import packages_dir

    return packages_dir(bpy.utils.extension_path_user(ADDON_PACKAGE, path="", create=False))


def register():
    import bpy

    from . import api
    from .blender_data import rig_removal
    from .environment import torch_install
    from .environment import torch_status as status
    from .ui.classes import CLASSES
    from .ui.live import register_live
    from .ui.properties import ContactForecastSceneSettings

    torch_install.activate(_packages_folder())     # a PyTorch installed by Install PyTorch
    status.refresh()
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.contact_forecast = bpy.props.PointerProperty(type=ContactForecastSceneSettings)
    register_live()
    rig_removal.add_handler()
    if sys.modules.get(API_MODULE) in (None, api):
        sys.modules[API_MODULE] = api


def unregister():
    import bpy

    from . import api
    from .blender_data import rig_removal
    from .environment import torch_install
    from .ui.classes import CLASSES
    from .ui.live import unregister_live

    if sys.modules.get(API_MODULE) is api:
        del sys.modules[API_MODULE]
    rig_removal.remove_handler()
    unregister_live()
    del bpy.types.Scene.contact_forecast
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
    torch_install.deactivate(_packages_folder())
