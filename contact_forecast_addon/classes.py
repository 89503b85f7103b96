"""Every class the add-on registers, in registration order (unregistered in reverse)."""
from __future__ import annotations

from .operators import CONTACT_FORECAST_OT_check_environment
from .preferences import ContactForecastPreferences
from .ui.panels import VIEW3D_PT_contact_forecast

CLASSES = (
    ContactForecastPreferences,
    CONTACT_FORECAST_OT_check_environment,
    VIEW3D_PT_contact_forecast,
)
