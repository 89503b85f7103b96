"""Contact Forecast: the extension's entry point (the Blender side lives in contact_forecast_addon)."""
from .contact_forecast_addon import register, unregister

__all__ = ["register", "unregister"]
