"""Operators (idname prefix `contact_forecast.`): thin wrappers that gather, call one function, report."""
from __future__ import annotations

import bpy

from . import status


class CONTACT_FORECAST_OT_check_environment(bpy.types.Operator):
    """Report the add-on version, whether PyTorch is available and the model's skeletons"""
    bl_idname = "contact_forecast.check_environment"
    bl_label = "Check Environment"
    bl_options = {'REGISTER'}

    def execute(self, context):
        if not status.torch_available():
            self.report({'ERROR'}, status.torch_status())
            return {'CANCELLED'}
        try:
            names = status.known_skeleton_names()
        except ImportError as ex:
            self.report({'ERROR'}, f"The forecast model could not be loaded: {ex}")
            return {'CANCELLED'}
        self.report({'INFO'}, f"Contact Forecast {status.addon_version()}; "
                              f"skeletons: {', '.join(names)}")
        return {'FINISHED'}
