"""The batch command's script path, kept for pipelines that run it (the command is in cli/):

    python contact_forecast_addon/batch.py 'shots/*.blend' --out results/ \\
        --extension dist/contact_forecast-0.1.0.zip
    blender -b --python contact_forecast_addon/batch.py -- 'shots/*.blend' --out results/

Run as a script, it puts the folder above this package (the repository root, or the installed
extension's folder) on sys.path in place of its own folder, so the add-on's modules import as
`contact_forecast_addon.*` and never as top-level ones, then runs `contact_forecast_addon.cli.main`.
"""
import os
import sys

if __name__ == "__main__":
    _package_folder = os.path.dirname(os.path.realpath(__file__))
    sys.path[:] = [p for p in sys.path if os.path.realpath(p or ".") != _package_folder]
    sys.path.insert(0, os.path.dirname(_package_folder))
    from contact_forecast_addon.cli import main

    sys.exit(main())
