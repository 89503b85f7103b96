"""The Blender side of Contact Forecast: bpy and mathutils are imported here and nowhere else.

Importing this package needs no bpy (pytest imports the repository root as a package, outside Blender):
the classes are imported when Blender calls register().
"""
from __future__ import annotations

# The extension's own module name (bl_ext.<repository>.contact_forecast): preferences are stored under it.
from .. import __package__ as ADDON_PACKAGE


def register():
    import bpy

    from .classes import CLASSES

    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    import bpy

    from .classes import CLASSES

    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
