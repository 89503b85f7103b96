"""Every class the add-on registers, in registration order (unregistered in reverse)."""
from __future__ import annotations

from .operators import (
                        CONTACT_FORECAST_OT_apply,
                        CONTACT_FORECAST_OT_check_environment,
                        CONTACT_FORECAST_OT_clear,
                        CONTACT_FORECAST_OT_clear_orphaned,
                        CONTACT_FORECAST_OT_export_joint_map,
                        CONTACT_FORECAST_OT_forecast,
                        CONTACT_FORECAST_OT_install_torch,
)
from .panels import VIEW3D_PT_contact_forecast
from .preferences import ContactForecastPreferences
from .properties import ContactForecastSceneSettings

CLASSES = (
    ContactForecastPreferences,
    ContactForecastSceneSettings,
    CONTACT_FORECAST_OT_check_environment,
    CONTACT_FORECAST_OT_forecast,
    CONTACT_FORECAST_OT_clear,
    CONTACT_FORECAST_OT_clear_orphaned,
    CONTACT_FORECAST_OT_apply,
    CONTACT_FORECAST_OT_export_joint_map,
    CONTACT_FORECAST_OT_install_torch,
    VIEW3D_PT_contact_forecast,
)
