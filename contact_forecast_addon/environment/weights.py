"""The forecast networks: which weights files, backend and device the settings and preferences name, the
Forecaster loaded from them (cached while the files are unchanged), and their header for the panel.

The numpy engine runs the shipped networks with nothing beyond Blender's own numpy; PyTorch is needed
only where it is asked for (backend torch, or a CUDA / MPS device)."""
from __future__ import annotations

import os

from ..errors import ForecastError
from ..settings import ForecastSettings
from . import torch_status

_FORECASTERS: dict = {}
_FAILURES: dict = {}


def preferences_of(context):
    """The add-on's preferences (None while the add-on is not enabled under its extension name)."""
    from .. import ADDON_PACKAGE

    addon = context.preferences.addons.get(ADDON_PACKAGE)
    return None if addon is None else addon.preferences


def weights_paths(context, settings) -> tuple[str | None, str | None, str]:
    """(contact file, motion file, device): the settings', else the preferences'; None = the shipped file."""
    import bpy

    prefs = preferences_of(context)
    contact = settings.contact_weights or (prefs.contact_weights if prefs else "")
    motion = settings.motion_weights or (prefs.motion_weights if prefs else "")
    device = settings.device or (prefs.device.lower() if prefs else "auto")
    contact = bpy.path.abspath(contact) if contact else None
    motion = bpy.path.abspath(motion) if motion else None
    return contact, motion, device


def backend_of(context, settings) -> str:
    """auto, numpy or torch: the settings', else the preferences'."""
    prefs = preferences_of(context)
    return settings.backend or (prefs.backend.lower() if prefs else "auto")


def cpu_threads(context) -> int:
    """The CPU threads a forecast uses: Blender's (scene › Render › Performance, or `blender --threads`,
    which the batch command sets per file), so numpy's BLAS and PyTorch follow them."""
    return max(1, int(context.scene.render.threads)) if context.scene is not None else 0


def _stamp(path):
    try:
        st = os.stat(path)
        return (path, st.st_mtime_ns, st.st_size)
    except (OSError, TypeError):
        return (path, None, None)


def load_forecaster(context, settings: ForecastSettings | None = None):
    """The two-stage Forecaster the settings name (cached while its files are unchanged)."""
    settings = settings or ForecastSettings()
    contact, motion, device = weights_paths(context, settings)
    backend = backend_of(context, settings)
    if backend == "torch" or device in ("cuda", "mps"):
        if not torch_status.torch_available():
            raise ForecastError(torch_status.torch_missing_message(backend, device))
        problem = torch_status.torch_version_problem()
        if problem:
            raise ForecastError(problem)
    key = (_stamp(contact), _stamp(motion), backend, device, settings.seed)
    if key in _FORECASTERS:
        forecaster = _FORECASTERS[key]
    elif key in _FAILURES:                  # the panel asks on every redraw: do not re-read a bad file
        raise ForecastError(_FAILURES[key])
    else:
        try:
            forecaster = _read_forecaster(contact, motion, backend, device, settings.seed)
        except ForecastError as e:
            _FAILURES.clear()
            _FAILURES[key] = str(e)
            raise
        _FORECASTERS.clear()            # one model in memory at a time
        _FORECASTERS[key] = forecaster
    forecaster.threads = cpu_threads(context) or None
    return forecaster


def _read_forecaster(contact, motion, backend, device, seed):
    from ...model.checkpoint import CheckpointError
    from ...model.forecaster import DEFAULT_MOTION_WEIGHTS, Forecaster

    if motion is None and not DEFAULT_MOTION_WEIGHTS.exists():
        raise ForecastError(
            "This build of Contact Forecast has no trained weights yet (model/weights/motion_lite.safetensors "
            "is missing): choose Motion and Contact weights files in Preferences › Add-ons › Contact Forecast")
    try:
        return Forecaster.from_files(contact, motion, device=device, seed=seed, skeleton="smplx22", backend=backend)
    except CheckpointError as e:
        raise ForecastError(f"The forecast weights cannot be used: {e}. Choose other weights files in "
                            f"Preferences › Add-ons › Contact Forecast") from None
    except ValueError as e:
        raise ForecastError(f"{e}: choose another backend or device in Preferences › Add-ons › Contact Forecast") \
            from None


def checkpoint_info(context, settings: ForecastSettings | None = None) -> dict | None:
    """P, T, fps, σ, radius, N and the contact distance of the motion checkpoint the settings name
    (None when the file is missing or unreadable); for the panel. Reads the file's header only:
    no network built."""
    from ...model.checkpoint import DEFAULT_MOTION_WEIGHTS, CheckpointError, read_meta

    _, motion, _ = weights_paths(context, settings or ForecastSettings())
    try:
        m = read_meta(motion or DEFAULT_MOTION_WEIGHTS)
    except CheckpointError:
        return None
    return {"past": m.past, "future": m.future, "fps": m.fps, "sigma": m.sigma, "radius": m.radius,
            "num_points": m.num_points, "contact_distance": m.contact_distance}
