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


def collection_named(name: str, what: str):
    """The collection called `name` (None for ""); `what` names its role in the error."""
    import bpy

    if not name:
        return None
    coll = bpy.data.collections.get(name)
    if coll is None:
        raise ForecastError(f"There is no collection named {name!r} (the {what} collection): choose another")
    return coll
