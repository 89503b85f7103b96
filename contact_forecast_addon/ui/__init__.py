"""Panels of the 3D View sidebar tab "Forecast"."""
