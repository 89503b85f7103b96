"""What a forecast owns, recorded in ID custom properties so Clear works after save and reopen (bpy).

The forecast is shown through its own action: a copy of the user's action with the forecast keys
after the current frame. While it is shown, the user's action is kept by a fake user (and by the
record's pointer) and is never modified; Clear reassigns it and removes the copy; Apply writes the
forecast keys into it, only when asked.

Everything else a forecast makes (its collection, contact empties and their actions, the contact-map
preview's object, mesh, node group and materials) is listed by ID pointer in the record's "parts"
and tagged with PART, so Clear removes exactly those, after save and reopen too.

Ownership follows the object, not the record: a duplicated rig (Shift+D) carries a copy of the record
whose parts are still the original's (Blender remaps the pointers of what it duplicated, here the
forecast action, and keeps the others), so a record's action and parts count for an object only
where their owner tag names that object.
"""
from __future__ import annotations

from dataclasses import dataclass

import bpy

from . import keying

RECORD = "contact_forecast"            # on the armature object: the record of its forecast
OWNER = "contact_forecast_owner"       # on the forecast action: the armature it belongs to
PART = "contact_forecast_part"         # on every other ID a forecast made: the armature it belongs to


@dataclass
class ForecastRecord:
    forecast_action: object     # bpy.types.Action or None (deleted by hand)
    user_action: object         # bpy.types.Action or None (the rig had none)
    user_slot: str
    user_fake_user: bool
    created_animation_data: bool
    user_extrapolation: str     # the rig's action extrapolation, when the forecast changed it ("" if not)
    frame: int
    end: int
    channels: list              # "data_path|index" of every keyed channel
    parts: list                 # the other IDs the forecast made (None where deleted by hand)
    user_values: dict | None = None   # "data_path|index" -> value, for keyed channels the user's action does
                                      # not animate: what they were before the forecast animated them
    written: list | None = None       # the values keyed, channels × frames (frame + 1 … end), flat
    baked: list | None = None         # new channels whose curves start with the NLA strips' past


def _owned_by(id_data, tag: str, obj) -> bool:
    return id_data is not None and id_data.get(tag) == obj


def record_of(obj) -> ForecastRecord | None:
    """The record of the forecast shown on `obj`, with only the action and parts `obj` owns."""
    data = obj.get(RECORD)
    if data is None or not hasattr(data, "get"):
        return None
    action = data.get("forecast_action")
    return ForecastRecord(
        forecast_action=action if _owned_by(action, OWNER, obj) else None, user_action=data.get("user_action"),
        user_slot=str(data.get("user_slot", "")), user_fake_user=bool(data.get("user_fake_user", False)),
        created_animation_data=bool(data.get("created_animation_data", False)),
        user_extrapolation=str(data.get("user_extrapolation", "")),
        frame=int(data.get("frame", 0)), end=int(data.get("end", 0)),
        channels=list(data.get("channels", [])), parts=_own_parts(obj, data.get("parts", [])),
        user_values=dict(zip(data.get("user_channels", []), data.get("user_values", []))),
        written=list(data.get("written", [])), baked=list(data.get("baked", [])))


def _own_parts(obj, parts) -> list:
    """The parts of a record that `obj` owns (a duplicate's record also lists its original's)."""
    return [p for p in parts if _owned_by(p, PART, obj)]


def _holders(action, obj) -> list:
    """The other objects whose shown forecast keeps `action` as their user's action."""
    out = []
    for other in bpy.data.objects:
        if other != obj and RECORD in other.keys():
            rec = record_of(other)
            if rec is not None and rec.user_action == action:
                out.append(other)
    return out


def is_forecast_part(id_data) -> bool:
    """True for the objects, meshes, collections... a forecast made besides its action."""
    return id_data is not None and PART in id_data


def is_forecast_action(action) -> bool:
    return action is not None and OWNER in action


def user_action(obj):
    """The animator's own action of `obj`: the recorded one while a forecast is shown."""
    rec = record_of(obj)
    if rec is not None:
        return rec.user_action
    ad = obj.animation_data
    action = None if ad is None else ad.action
    return None if is_forecast_action(action) else action


def show_user_action(obj, rec: ForecastRecord) -> None:
    """Temporarily show the user's action (to read the past from it); `show_forecast` undoes it."""
    keying.assign_action(obj, rec.user_action, rec.user_slot)
    _restore_user_values(obj, rec)


def show_forecast(obj, rec: ForecastRecord) -> None:
    if rec.forecast_action is not None:
        keying.assign_action(obj, rec.forecast_action, rec.user_slot)


def create_forecast_action(obj, frame: int):
    """A copy of the user's action (or a new action), assigned to `obj`, and the record of it.

    Returns (forecast action, channel container of obj in it). Nothing of the user's is modified but
    their action's fake-user flag, which the record restores on Clear.
    """
    ad = obj.animation_data
    created = ad is None
    source = user_action(obj)
    slot = keying.assigned_slot_identifier(obj) if source is not None else ""
    if source is not None:
        forecast = source.copy()
        forecast.name = f"{source.name} [forecast]"
    else:
        forecast = bpy.data.actions.new(f"{obj.name} [forecast]")
    forecast.use_fake_user = False
    forecast[OWNER] = obj
    record = {"forecast_action": forecast, "user_slot": slot, "frame": int(frame), "end": int(frame),
              "created_animation_data": int(created), "channels": []}
    if source is not None:
        record["user_action"] = source
        holders = _holders(source, obj)             # another rig sharing the action shows a forecast
        record["user_fake_user"] = int(record_of(holders[0]).user_fake_user if holders else source.use_fake_user)
        source.use_fake_user = True
    elif ad is not None and len(ad.nla_tracks):
        # Animated by NLA strips only: the new action must not hold its first key over the past.
        record["user_extrapolation"] = ad.action_extrapolation
        ad.action_extrapolation = 'HOLD_FORWARD'
    obj[RECORD] = record
    keying.assign_action(obj, forecast, slot)
    return forecast, keying.channelbag(obj, forecast)


def finish_record(obj, end: int, channels: list, user_values: dict | None = None, written=(), baked=()) -> None:
    """The forecast's last frame, its keyed channels ("data_path|index"), the values of those the
    user's action does not animate (the forecast's action sets them; Clear puts these back), and the
    values it keyed (channels × frames, flat; user_keys.py tells the user's own keys by them), and the
    new channels whose curves start with the NLA strips' past (read/nla_past.py)."""
    obj[RECORD]["end"] = int(end)
    obj[RECORD]["channels"] = list(channels)
    obj[RECORD]["written"] = [float(v) for v in written]
    obj[RECORD]["baked"] = list(baked)
    values = user_values or {}
    obj[RECORD]["user_channels"] = list(values)
    obj[RECORD]["user_values"] = [float(v) for v in values.values()]


def _set_channel(obj, path: str, index: int, value: float) -> None:
    """Set what the F-curve (path, index) of `obj` animates; a property that no longer exists is skipped."""
    try:
        if path.endswith('"]'):                             # a custom property: owner["name"]
            cut = path.rindex('["')
            owner = obj.path_resolve(path[:cut]) if cut else obj
            key = path[cut + 2:-2].replace('\\"', '"').replace('\\\\', '\\')
            if key in owner.keys():
                owner[key] = type(owner[key])(value)
            return
        owner_path, _, prop = path.rpartition(".")
        owner = obj.path_resolve(owner_path) if owner_path else obj
        current = getattr(owner, prop)
        if hasattr(current, "__setitem__"):
            current[index] = value
        else:
            setattr(owner, prop, type(current)(value))
    except (ValueError, AttributeError, KeyError, TypeError):
        pass


def _restore_user_values(obj, rec: ForecastRecord) -> None:
    for entry, value in (rec.user_values or {}).items():
        path, _, index = entry.rpartition("|")
        _set_channel(obj, path, int(index), value)
    if rec.user_values:
        obj.update_tag()                # drivers reading custom properties run again


def own(obj, *ids) -> None:
    """Record IDs made for the forecast shown on `obj`, so that Clear removes them."""
    for id_data in ids:
        id_data[PART] = obj
    record = obj[RECORD]
    record["parts"] = _own_parts(obj, record.get("parts", [])) + list(ids)


def forecast_collection(context, obj):
    """The collection holding what the forecast on `obj` shows in the scene (made on first use,
    linked into the scene's own collection)."""
    for part in _own_parts(obj, obj[RECORD].get("parts", [])):
        if isinstance(part, bpy.types.Collection):
            return part
    coll = bpy.data.collections.new(f"{obj.name} [forecast]")
    context.scene.collection.children.link(coll)
    own(obj, coll)
    return coll


def _remove_parts(parts: list) -> None:
    parts = [p for p in parts if p is not None]
    if not parts:
        return
    # What the user put into a forecast collection (objects, collections) survives its removal:
    # it moves to the scene's own collection.
    owned = set(parts)
    for coll in (p for p in parts if isinstance(p, bpy.types.Collection)):
        objects = [ob for ob in coll.objects if ob not in owned and len(ob.users_collection) == 1]
        children = [c for c in coll.children if c not in owned]
        for scene in bpy.data.scenes:
            if coll not in scene.collection.children_recursive:
                continue
            for ob in objects:
                if scene.collection.objects.get(ob.name) != ob:
                    scene.collection.objects.link(ob)
            for child in children:
                if scene.collection.children.get(child.name) != child:
                    scene.collection.children.link(child)
    bpy.data.batch_remove(parts)


def remove_forecast(obj) -> bool:
    """Remove the forecast of `obj` and show the user's action again. False when there was none."""
    rec = record_of(obj)
    if rec is None:
        return False
    ad = obj.animation_data
    if ad is not None:
        if rec.user_action is not None:
            keying.assign_action(obj, rec.user_action, rec.user_slot)
        else:
            ad.action = None
    _restore_user_values(obj, rec)
    if rec.user_action is not None and not _holders(rec.user_action, obj):
        rec.user_action.use_fake_user = rec.user_fake_user
    if rec.user_extrapolation and ad is not None:
        ad.action_extrapolation = rec.user_extrapolation
    forecast = rec.forecast_action
    del obj[RECORD]
    _remove_parts(rec.parts)
    if forecast is not None and forecast.name in bpy.data.actions:
        bpy.data.actions.remove(forecast)
    ad = obj.animation_data
    if (rec.created_animation_data and ad is not None and ad.action is None and not len(ad.drivers)
            and not len(ad.nla_tracks)):
        obj.animation_data_clear()
    return True


def orphaned_rigs() -> list:
    """Rigs that record a forecast but are in no scene: deleted while their forecast was shown (the
    record's pointers keep them, and everything the forecast made, from ever being purged)."""
    return [o for o in bpy.data.objects if RECORD in o.keys() and not o.users_scene]


def _made_kinds() -> tuple:
    """The kinds of data-block a forecast makes."""
    return (bpy.data.actions, bpy.data.objects, bpy.data.meshes, bpy.data.collections, bpy.data.node_groups,
            bpy.data.materials)


def orphaned_ids() -> list:
    """What a forecast made that no rig in a scene owns any more: the forecasts of `orphaned_rigs`, and
    forecast actions and parts whose rig is gone or no longer records them."""
    out = []
    for collection in _made_kinds():
        for id_data in collection:
            tag = OWNER if is_forecast_action(id_data) else PART if is_forecast_part(id_data) else None
            if tag is None:
                continue
            owner = id_data.get(tag)
            rec = record_of(owner) if owner is not None else None
            if rec is None or not owner.users_scene:
                out.append(id_data)
            elif tag == OWNER and rec.forecast_action != id_data:
                out.append(id_data)
            elif tag == PART and id_data not in rec.parts:
                out.append(id_data)
    return out


def forecast_without_rig() -> bool:
    """Whether a forecast action's rig is gone or in no scene (the forecast actions are few: cheap enough
    for every depsgraph update)."""
    for action in bpy.data.actions:
        if is_forecast_action(action):
            owner = action.get(OWNER)
            if owner is None or not owner.users_scene:
                return True
    return False


def has_orphans() -> bool:
    """Cheap enough for a panel: a rig in no scene with a record, or a forecast action without its rig."""
    return forecast_without_rig() or bool(orphaned_rigs())


def clear_orphaned_forecasts() -> int:
    """Remove the forecasts of deleted rigs (as Clear would: the user's action and its fake-user flag
    back, everything the forecast made removed), then any other orphaned forecast data (`orphaned_ids`),
    so that the rigs themselves go with the next purge or save. Returns how many IDs were removed."""
    before = sum(len(c) for c in _made_kinds())
    for obj in orphaned_rigs():
        remove_forecast(obj)
    stray = orphaned_ids()
    if stray:
        bpy.data.batch_remove(stray)
    return before - sum(len(c) for c in _made_kinds())
