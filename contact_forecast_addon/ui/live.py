"""Live forecast: while it is on, the rig's forecast follows the animator's changes to its past.

A timer (bpy.app.timers) looks every LOOK_EVERY seconds at a stamp of the rig's past (read/rig_stamp.py:
keys, handles, free bones, no frame evaluated) and at the current frame. It forecasts again, from the
panel's settings, once the stamp has stayed changed for the panel's delay (0.3 s), or when the current
frame rests outside the shown forecast (before its first observed frame or after its last key); never
while the animation plays, so scrubbing through the forecast to judge it keeps it. Nothing runs in a
depsgraph handler: a look costs milliseconds, a forecast runs on the timer and blocks the interface
for no longer than one forecast.

Live forecasts push no undo step, so Ctrl+Z after an edit returns to the state before it, with the
forecast shown then. The toggle lives on the window manager, which files do not save: a file saved
with Live on opens with it off. Turning it off leaves the last forecast as it is.

Headless (no event loop, timers never fire) `live_update(context, now)` is the timer's step.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import bpy

from .. import api
from ..blender_data import ownership
from ..errors import ForecastError
from ..read.rig_stamp import past_stamp
from .properties import panel_forecast_settings, record_failure, record_result, settings_of

LOOK_EVERY = 0.1


@dataclass
class Watch:
    rig: str                    # the armature object's name
    frame: int = 0              # the shown forecast's last observed frame
    end: int = 0                # its last keyed frame (0: Live has seen no forecast on the rig yet)
    made_from: tuple | None = None    # (frame, stamp) the shown forecast was made from; None: none yet
    seen: tuple | None = None   # (frame, stamp) at the last look
    changed: float = 0.0        # when `seen` last changed (time.monotonic)
    result: object = None       # the ForecastResult of Live's last forecast


_WATCH: list[Watch] = []        # the one rig Live follows (empty: Live is off)


def watching() -> str:
    """The name of the rig Live follows ("" when Live is off)."""
    return _WATCH[0].rig if _WATCH else ""


def last_forecast():
    """The ForecastResult of Live's last forecast (None when it made none)."""
    return _WATCH[0].result if _WATCH else None


def start_live(context, obj) -> None:
    """Follow `obj`: its shown forecast is the one to keep up to date (forecast at once if it has none)."""
    watch = Watch(obj.name, changed=time.monotonic())
    rec = ownership.record_of(obj)
    if rec is not None and rec.forecast_action is not None:
        watch.frame, watch.end = rec.frame, rec.end
        watch.made_from = watch.seen = (rec.frame, past_stamp(obj, rec.frame))
        watch.changed = 0.0
    _WATCH[:] = [watch]
    if not bpy.app.timers.is_registered(_tick):
        bpy.app.timers.register(_tick, first_interval=LOOK_EVERY)


def stop_live() -> None:
    _WATCH.clear()
    if bpy.app.timers.is_registered(_tick):
        bpy.app.timers.unregister(_tick)


def _playing(context) -> bool:
    return any(window.screen is not None and window.screen.is_animation_playing
               for window in context.window_manager.windows)


def live_update(context, now: float | None = None) -> str:
    """One look (the timer's step). Returns what it did: "off", "playing", "busy" (a forecast is under
    way), "unchanged", "waiting", "forecast" or "failed" (the error is on the panel; Live waits for the
    next change)."""
    if not _WATCH:
        return "off"
    watch = _WATCH[0]
    obj = bpy.data.objects.get(watch.rig)
    if obj is None or obj.type != 'ARMATURE' or (watch.end and ownership.record_of(obj) is None):
        _turn_off(context)              # the rig went, or its forecast was cleared or applied
        return "off"
    if _playing(context):
        return "playing"
    if api.forecast_running():
        return "busy"                   # the Forecast button's steps are under way
    now = time.monotonic() if now is None else now
    current = context.scene.frame_current
    frame = watch.frame if watch.end and watch.frame <= current <= watch.end else current
    seen = (frame, past_stamp(obj, frame))
    if seen != watch.seen:
        watch.seen, watch.changed = seen, now
    if seen == watch.made_from:
        return "unchanged"
    if now - watch.changed < settings_of(context).live_delay:
        return "waiting"
    try:
        result = api.forecast(context, obj, frame, panel_forecast_settings(context))
    except ForecastError as e:
        record_failure(context, str(e))
        watch.made_from = seen          # tried: wait for the next change
        return "failed"
    record_result(context, result)
    watch.result = result
    rec = ownership.record_of(obj)
    watch.frame, watch.end = result.frame, rec.end
    watch.made_from = watch.seen = (result.frame, past_stamp(obj, result.frame))
    return "forecast"


def _turn_off(context) -> None:
    stop_live()
    wm = context.window_manager
    if getattr(wm, "contact_forecast_live", False):
        wm.contact_forecast_live = False


def _tick():
    context = bpy.context
    try:
        live_update(context)
    except Exception as e:             # a timer that raises is dropped by Blender: say why and stop
        import traceback

        traceback.print_exc()
        record_failure(context, f"Live stopped: {type(e).__name__}: {e}")
        _turn_off(context)
        return None
    return LOOK_EVERY if _WATCH else None


def toggle_live(wm, context) -> None:
    """The Live toggle's update: start following the panel's (or the active) armature, or stop."""
    if not wm.contact_forecast_live:
        stop_live()
        return
    panel = settings_of(context)
    obj = panel.armature or context.active_object
    if obj is None or obj.type != 'ARMATURE':
        record_failure(context, "Live needs an armature: choose one on the panel or make one active")
        wm.contact_forecast_live = False
        return
    start_live(context, obj)


@bpy.app.handlers.persistent
def _stop_on_load(*_args) -> None:
    """A file opened has Live off: its window manager's (never saved), and the one kept when files are
    opened without their UI."""
    stop_live()
    for wm in bpy.data.window_managers:
        if wm.contact_forecast_live:
            wm.contact_forecast_live = False


def register_live() -> None:
    bpy.types.WindowManager.contact_forecast_live = bpy.props.BoolProperty(
        name="Live", default=False, update=toggle_live,
        description="Forecast again whenever the rig's past changes (keys, free bones) or the current frame "
                    "rests outside the forecast; not saved with the file")
    if _stop_on_load not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.append(_stop_on_load)


def unregister_live() -> None:
    stop_live()
    if _stop_on_load in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_stop_on_load)
    del bpy.types.WindowManager.contact_forecast_live
