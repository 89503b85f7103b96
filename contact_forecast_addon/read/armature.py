"""The objects a forecast is asked about, checked before anything is read: the armature and the
include and exclude collections."""
from __future__ import annotations

from ..errors import ForecastError


def armature_object(armature):
    """The armature object (an object or its name), refused with a reason when it cannot be forecast."""
    import bpy

    if isinstance(armature, str):
        obj = bpy.data.objects.get(armature)
        if obj is None:
            raise ForecastError(f"There is no object named {armature!r}: choose an armature")
    else:
        obj = armature
    if obj is None:
        raise ForecastError("No armature chosen: select the character's armature (or set it in the Forecast panel)")
    if obj.type != 'ARMATURE':
        raise ForecastError(f"{obj.name!r} is a {obj.type.lower()} object, not an armature: choose the "
                            f"character's armature")
    if obj.library is not None:
        raise ForecastError(f"Armature {obj.name!r} is linked from {obj.library.filepath}: make a library "
                            f"override of it first, so its animation can be edited")
    if obj.mode == 'EDIT':
        raise ForecastError(f"Armature {obj.name!r} is in Edit Mode: switch to Object or Pose Mode")
    if not len(obj.data.bones):
        raise ForecastError(f"Armature {obj.name!r} has no bones")
    return obj


def require_evaluated(context, obj) -> None:
    """Refuse an armature the scene does not evaluate: its pose would read the same at every frame (a
    forecast from a frozen past). Disabled in viewports (the monitor icon), in an excluded collection,
    in a collection disabled in viewports, or not in the scene at all; hidden (the eye) is evaluated."""
    if obj.evaluated_get(context.evaluated_depsgraph_get()).is_evaluated:
        return
    if obj.name not in context.scene.objects:
        why = f"is not in the scene {context.scene.name!r}: link it to one of its collections"
    elif obj.name not in context.view_layer.objects:
        why = (f"is only in collections excluded from the view layer {context.view_layer.name!r}: tick its "
               f"collection's checkbox in the Outliner")
    elif obj.hide_viewport:
        why = "is disabled in viewports (the monitor icon in the Outliner): enable it"
    else:
        why = "is in a collection disabled in viewports (the monitor icon in the Outliner): enable the collection"
    raise ForecastError(f"Armature {obj.name!r} {why}. Blender does not evaluate its animation there, so its "
                        f"past would read as one frozen pose")


def collection_named(name: str, what: str):
    """The collection called `name` (None for ""); `what` names its role in the error."""
    import bpy

    if not name:
        return None
    coll = bpy.data.collections.get(name)
    if coll is None:
        raise ForecastError(f"There is no collection named {name!r} (the {what} collection): choose another")
    return coll
