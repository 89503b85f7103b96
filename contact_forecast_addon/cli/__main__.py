"""`python -m contact_forecast_addon.cli ARGS`: the batch command (see __init__.py)."""
import sys

from . import main

sys.exit(main())
