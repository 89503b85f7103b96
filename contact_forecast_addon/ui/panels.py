"""The "Forecast" tab of the 3D View sidebar (N panel)."""
from __future__ import annotations

import bpy

from .. import status
from ..operators import CONTACT_FORECAST_OT_check_environment


class VIEW3D_PT_contact_forecast(bpy.types.Panel):
    bl_idname = "VIEW3D_PT_contact_forecast"
    bl_label = "Contact Forecast"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Forecast"

    def draw(self, context):
        layout = self.layout
        layout.label(text=f"Version {status.addon_version()}")
        layout.label(text=status.torch_status(),
                     icon='CHECKMARK' if status.torch_available() else 'ERROR')
        if status.torch_available():
            try:
                names = status.known_skeleton_names()
            except ImportError as ex:
                layout.label(text=f"Model not loaded: {ex}", icon='ERROR')
            else:
                layout.label(text="Skeletons: " + ", ".join(names))
        layout.operator(CONTACT_FORECAST_OT_check_environment.bl_idname)
