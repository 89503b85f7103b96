"""Add-on preferences (Edit > Preferences > Add-ons > Contact Forecast)."""
from __future__ import annotations

import bpy

from . import ADDON_PACKAGE, status


class ContactForecastPreferences(bpy.types.AddonPreferences):
    # Extensions are addressed by their full module name, bl_ext.<repository>.contact_forecast.
    bl_idname = ADDON_PACKAGE

    def draw(self, context):
        layout = self.layout
        layout.label(text=f"Contact Forecast {status.addon_version()}")
        layout.label(text=status.torch_status(),
                     icon='CHECKMARK' if status.torch_available() else 'ERROR')
