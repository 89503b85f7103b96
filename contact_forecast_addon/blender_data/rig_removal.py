"""A rig deleted while its forecast is shown takes its forecast with it (bpy).

A depsgraph handler only looks — is any forecast action's rig gone or in no scene? — and when one is,
registers `remove_orphaned_forecasts` on a timer, which removes them as Clear Orphaned Forecasts does
(the user's action and its fake-user flag back, everything the forecast made gone). Data is never
removed inside the handler: the timer runs in the main loop, outside the depsgraph's evaluation.
Undo still brings the rig back with its forecast (the deletion's undo step holds both).
"""
from __future__ import annotations

import bpy
from bpy.app.handlers import persistent

from . import ownership


def remove_orphaned_forecasts():
    """The timer: remove the forecasts of deleted rigs; runs once."""
    ownership.clear_orphaned_forecasts()
    return None


@persistent
def notice_deleted_rigs(scene, depsgraph=None) -> None:
    if ownership.forecast_without_rig() and not bpy.app.timers.is_registered(remove_orphaned_forecasts):
        bpy.app.timers.register(remove_orphaned_forecasts, first_interval=0.0)


def add_handler() -> None:
    if notice_deleted_rigs not in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.append(notice_deleted_rigs)


def remove_handler() -> None:
    while notice_deleted_rigs in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.remove(notice_deleted_rigs)
    if bpy.app.timers.is_registered(remove_orphaned_forecasts):
        bpy.app.timers.unregister(remove_orphaned_forecasts)
