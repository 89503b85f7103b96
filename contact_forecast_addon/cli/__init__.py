"""The batch command: forecast many .blend files headless, for pipelines.

Under the bpy module (the Python that has the bpy wheel and torch), from the repository root::

    python contact_forecast_addon/batch.py 'shots/*.blend' --out results/ \\
        --extension dist/contact_forecast-0.1.0.zip
    python -m contact_forecast_addon.cli 'shots/*.blend' --out results/ --extension ...

Under Blender, with the extension installed and enabled::

    blender -b --python contact_forecast_addon/batch.py -- 'shots/*.blend' --out results/

The data flows through four modules: `arguments` checks the options and plans each input's output,
`supervisor` runs one worker process per file (--jobs at once, --timeout each) and prints one JSON
line per file and a summary (exit 0 all succeeded, 1 some failed, 2 a usage error), `worker` does
one file inside Blender (open, forecast with `contact_forecast.forecast`, save a copy, render), and
`blender_setup` gives every process its Blender: private user folders, the extension, the API.

Plain Python at import (no bpy): bpy is imported by the worker when it runs.
"""
from .supervisor import main

__all__ = ["main"]
