"""Keys the animator sets while a forecast is shown (bpy).

They land in the forecast action, the one assigned. Before that action goes — Clear, Apply, the next
Forecast (which also reads its past from them) — they are moved into the user's own action, so nothing
set is lost. A key is the user's when the forecast did not write it: on a channel the forecast keyed,
a key after the current frame whose value is not the one written there (the record's "written"), or
one the user's action does not hold elsewhere; on any other channel, any key (frame and value) the
user's action does not hold.
"""
from __future__ import annotations

import numpy as np

from . import keying, ownership


def _same(a, b) -> np.ndarray:
    """np.isclose(a, b, rtol=1e-5, atol=1e-5) for finite values, without its cost per call (a forecast
    compares a few keys on each of hundreds of curves)."""
    return np.abs(a - b) <= 1e-5 + 1e-5 * np.abs(b)


def _held(x, y, ux, uy) -> np.ndarray:
    """Which keys (x, y) the curve with keys (ux, uy) holds, at the same frame with the same value."""
    if not len(ux):
        return np.zeros(len(x), bool)
    j = np.clip(np.searchsorted(ux, x), 1, len(ux)) - 1
    out = np.zeros(len(x), bool)
    for k in (j, np.minimum(j + 1, len(ux) - 1)):
        out |= (np.abs(ux[k] - x) < 1e-4) & _same(y, uy[k])
    return out


def user_keys(obj) -> list[tuple[str, int, float, float, str]]:
    """(data path, index, frame, value, interpolation) of every key the user set in the forecast action."""
    rec = ownership.record_of(obj)
    if rec is None or rec.forecast_action is None:
        return []
    source = keying.slot_channelbag(rec.forecast_action, rec.user_slot)
    user = None if rec.user_action is None else keying.slot_channelbag(rec.user_action, rec.user_slot)
    count = rec.end - rec.frame
    written = np.asarray(rec.written or (), np.float64)
    rows = {ch: written[i * count:(i + 1) * count] for i, ch in enumerate(rec.channels)
            if len(written) >= (i + 1) * count}
    found = []
    for fc in source.fcurves if source is not None else ():
        x, y = keying.key_points(fc)
        ufc = keying.find_fcurve(user, fc.data_path, fc.array_index)
        ours = _held(x, y, *keying.key_points(ufc))
        channel = f"{fc.data_path}|{fc.array_index}"
        if channel in (rec.baked or ()):
            ours |= x <= rec.frame + 1e-6              # the NLA strips' past the forecast copied in
        row = rows.get(channel)
        if row is not None:
            k = np.rint(x - rec.frame - 1).astype(int)
            keyed = (k >= 0) & (k < count) & (np.abs(x - np.rint(x)) < 1e-6)
            ours[keyed] = _same(y[keyed], row[k[keyed]])
            at = np.abs(x - rec.frame) < 1e-6          # the key the forecast puts at the current frame
            before = ufc.evaluate(rec.frame) if ufc is not None else (rec.user_values or {}).get(
                f"{fc.data_path}|{fc.array_index}")
            if before is not None:
                ours[at] |= _same(y[at], before)
        for i in np.flatnonzero(~ours):
            kp = fc.keyframe_points[int(i)]
            found.append((fc.data_path, fc.array_index, float(x[i]), float(y[i]), kp.interpolation))
    return found


def keep_user_keys(obj, saved: list | None = None) -> int:
    """Move the keys the user set in the shown forecast into their own action (made when the rig had
    none); the forecast stays shown. Returns how many keys were moved. With `saved`, what the move
    changed is appended to it, for `take_back`."""
    import bpy

    found = user_keys(obj)
    if not found:
        return 0
    rec = ownership.record_of(obj)
    user = rec.user_action
    if user is None:
        user = bpy.data.actions.new(f"{obj.name}Action")
        obj[ownership.RECORD]["user_action"] = user
        obj[ownership.RECORD]["user_fake_user"] = 0
        user.use_fake_user = True                 # kept while the forecast is shown, as a user's action is
    keying.assign_action(obj, user, rec.user_slot)
    try:
        bag = keying.channelbag(obj, user)
        if saved is not None:
            saved.append((obj, rec, user, {(path, index): _curve_state(keying.find_fcurve(bag, path, index))
                                           for path, index, *_ in found}))
        if not rec.user_slot:
            obj[ownership.RECORD]["user_slot"] = keying.assigned_slot_identifier(obj)
        put_keys(bag, found)
    finally:
        keying.assign_action(obj, rec.forecast_action, rec.user_slot)
    return len(found)


def _curve_state(fc) -> dict | None:
    """All a curve's keys are (frames, values, handles and their kinds), to put back; None for no curve."""
    if fc is None:
        return None
    points = fc.keyframe_points
    state = {}
    for prop in ("co", "handle_left", "handle_right"):
        state[prop] = np.empty(2 * len(points), np.float32)
        points.foreach_get(prop, state[prop])
    state["kinds"] = [(kp.interpolation, kp.handle_left_type, kp.handle_right_type) for kp in points]
    return state


def take_back(saved: list) -> None:
    """Undo what `keep_user_keys` changed (a cancelled or failed forecast leaves the file as it was):
    the user's curves as they were, an action it made removed."""
    import bpy

    for obj, rec, user, curves in reversed(saved):
        if rec.user_action is None:
            record = obj[ownership.RECORD]
            del record["user_action"]
            record["user_slot"], record["user_fake_user"] = rec.user_slot, int(rec.user_fake_user)
            bpy.data.actions.remove(user)
            continue
        bag = keying.slot_channelbag(user, rec.user_slot)
        for (path, index), state in curves.items():
            fc = keying.find_fcurve(bag, path, index)
            if state is None:
                bag.fcurves.remove(fc)
                continue
            fc.keyframe_points.clear()
            fc.keyframe_points.add(len(state["kinds"]))
            fc.keyframe_points.foreach_set("co", state["co"])
            for kp, (interpolation, left, right) in zip(fc.keyframe_points, state["kinds"]):
                kp.interpolation, kp.handle_left_type, kp.handle_right_type = interpolation, left, right
            fc.keyframe_points.foreach_set("handle_left", state["handle_left"])
            fc.keyframe_points.foreach_set("handle_right", state["handle_right"])
    saved.clear()


def put_keys(bag, found) -> None:
    """Insert `user_keys`' keys into a channel container, replacing keys at the same frames."""
    for path, index, frame, value, interpolation in found:
        fc = keying.ensure_fcurve(bag, path, index, keying.bone_group(path))
        kp = fc.keyframe_points.insert(frame, value, options={'FAST'})   # a key at the frame is replaced
        if kp is not None:
            kp.interpolation = interpolation
        fc.update()


def show_users_past(obj, saved: list | None = None) -> tuple[ownership.ForecastRecord | None, int]:
    """Before a forecast reads the past of a rig showing one: the user's keys moved into their action,
    which is shown (`ownership.show_forecast` shows the forecast again; `take_back(saved)` undoes the
    move). (record, keys moved)."""
    kept = keep_user_keys(obj, saved)
    rec = ownership.record_of(obj)
    if rec is not None:
        ownership.show_user_action(obj, rec)
    return rec, kept


def kept_message(obj, kept: int) -> str:
    return (f"{kept} key{'s' if kept != 1 else ''} set while the forecast was shown moved into the action "
            f"{ownership.user_action(obj).name!r}")
