"""The one place that knows how Blender stores keys: legacy actions (4.2, 4.3), slotted actions
(4.4, 4.5) and 5.0 (legacy API removed); see docs/blender.md, "Keys".

Keys are written in bulk (`keyframe_points.add` + `foreach_set`), never one `keyframe_insert` at a time.
"""
from __future__ import annotations

import bpy
import numpy as np

SLOTTED = "slots" in bpy.types.Action.bl_rna.properties     # 4.4+
GROUP_IN_NEW = bpy.app.version >= (5, 0)               # channelbag.fcurves.new(..., group_name=)

_KEY_RNA = bpy.types.Keyframe.bl_rna.properties
INTERPOLATION = {k: v.value for k, v in _KEY_RNA["interpolation"].enum_items.items()}
HANDLE = {k: v.value for k, v in _KEY_RNA["handle_left_type"].enum_items.items()}


# -- actions, slots, channel containers --------------------------------------------------------------

def assigned_slot_identifier(id_data) -> str:
    """The identifier of the slot id_data's action is shown through ("" on 4.2/4.3 or when none)."""
    ad = id_data.animation_data
    if not SLOTTED or ad is None or ad.action_slot is None:
        return ""
    return ad.action_slot.identifier


def find_slot(action, identifier: str):
    if not SLOTTED or not identifier:
        return None
    for slot in action.slots:
        if slot.identifier == identifier:
            return slot
    return None


def assign_action(id_data, action, slot_identifier: str = "") -> None:
    """Show `action` on id_data (None unassigns), through the slot named `slot_identifier` when given."""
    ad = id_data.animation_data or id_data.animation_data_create()
    ad.action = action
    if action is None or not SLOTTED:
        return
    slot = find_slot(action, slot_identifier)
    if slot is None:
        slot = ad.action_slot
    if slot is None and len(ad.action_suitable_slots):
        slot = ad.action_suitable_slots[0]
    if slot is None:
        slot = action.slots.new(id_type=id_data.id_type, name=id_data.name)
    if ad.action_slot != slot:
        ad.action_slot = slot


def channelbag(id_data, action):
    """The container (`.fcurves`) of the curves that animate id_data in `action`, which must be
    assigned to it: the action itself on 4.2/4.3, the slot's channelbag on 4.4+ (created as needed)."""
    if not SLOTTED:
        return action
    ad = id_data.animation_data
    slot = ad.action_slot
    if slot is None:
        assign_action(id_data, action)
        slot = ad.action_slot
    layer = action.layers[0] if len(action.layers) else action.layers.new("Layer")
    strip = layer.strips[0] if len(layer.strips) else layer.strips.new(type='KEYFRAME')
    return strip.channelbag(slot, ensure=True)


def existing_channelbag(id_data, action):
    """Like `channelbag`, but None instead of creating anything."""
    if not SLOTTED:
        return action
    ad = id_data.animation_data
    slot = None if ad is None else ad.action_slot
    return None if slot is None else slot_channelbag(action, slot.identifier)


def slot_channelbag(action, identifier: str):
    """The curves of `action` for the slot `identifier` (the action itself on 4.2/4.3); None if none."""
    if not SLOTTED:
        return action
    slot = find_slot(action, identifier)
    for layer in action.layers if slot is not None else ():
        for strip in layer.strips:
            bag = strip.channelbag(slot)
            if bag is not None:
                return bag
    return None


def iter_fcurves(action):
    """Every F-curve of an action, all slots included."""
    if not SLOTTED:
        yield from action.fcurves
        return
    for layer in action.layers:
        for strip in layer.strips:
            for bag in strip.channelbags:
                yield from bag.fcurves


def find_fcurve(bag, data_path: str, index: int):
    return None if bag is None else bag.fcurves.find(data_path, index=index)


def ensure_fcurve(bag, data_path: str, index: int, group: str):
    fc = bag.fcurves.find(data_path, index=index)
    if fc is not None:
        return fc
    if not SLOTTED:
        return bag.fcurves.new(data_path, index=index, action_group=group)
    if GROUP_IN_NEW:
        return bag.fcurves.new(data_path, index=index, group_name=group)
    fc = bag.fcurves.new(data_path, index=index)          # 4.4/4.5: no group argument
    fc.group = bag.groups.get(group) or bag.groups.new(group)
    return fc


# -- bulk key editing ----------------------------------------------------------------------------------

def key_points(fc) -> tuple[np.ndarray, np.ndarray]:
    """A curve's key frames and values, two float64 arrays in one bulk read (empty for no curve)."""
    if fc is None:
        return np.zeros(0), np.zeros(0)
    co = np.empty(2 * len(fc.keyframe_points), np.float64)
    fc.keyframe_points.foreach_get("co", co)
    return co[0::2], co[1::2]


def key_frames(fc) -> np.ndarray:
    return key_points(fc)[0]


def bone_group(data_path: str) -> str:
    """The channel group a curve is filed under: the bone's name for `pose.bones["…"]…`, else none."""
    return data_path.split('"')[1] if data_path.startswith("pose.bones[") else ""


def _bezier_split(p0, p1, p2, p3, frame):
    """Split a key-to-key cubic at x = frame: (new right handle of the left key, the point, its left handle,
    its right handle on the old curve)."""
    p0, p1, p2, p3 = (np.asarray(p, float) for p in (p0, p1, p2, p3))
    lo, hi = 0.0, 1.0
    for _ in range(60):                 # x(u) rises monotonically on a key-to-key segment
        u = 0.5 * (lo + hi)
        x = ((1 - u) ** 3 * p0[0] + 3 * (1 - u) ** 2 * u * p1[0] + 3 * (1 - u) * u ** 2 * p2[0]
             + u ** 3 * p3[0])
        lo, hi = (u, hi) if x < frame else (lo, u)
    u = 0.5 * (lo + hi)
    q0, q1, q2 = p0 + u * (p1 - p0), p1 + u * (p2 - p1), p2 + u * (p3 - p2)
    r0, r1 = q0 + u * (q1 - q0), q1 + u * (q2 - q1)
    s = r0 + u * (r1 - r0)
    s[0] = frame
    return q0, s, r0, r1


def cut_after(fc, frame: float, until: float = float("inf")) -> None:
    """Remove the keys in (frame, until], leaving the curve up to `frame` exactly as it was.

    A key is put at `frame` when a segment crosses it (Bézier segments split in place), and the
    handles of the keys that shape the remaining past are frozen, so re-computed automatic handles
    cannot bend it. The outgoing handle at `frame` is made one third of a frame long.
    """
    points = fc.keyframe_points
    xs = key_frames(fc)
    after = np.flatnonzero(xs > frame + 1e-6)
    if not len(after):
        return
    first_after = int(after[0])
    removed = [int(i) for i in after if xs[i] <= until + 1e-6]
    if first_after == 0:
        # Nothing before `frame`: the curve held its first key's value up to it.
        value = fc.evaluate(frame)
        for i in reversed(removed):
            points.remove(points[i], fast=True)
        kp = points.insert(frame, value)
        kp.interpolation = 'BEZIER'
        fc.update()
        return
    prev, nxt = points[first_after - 1], points[first_after]
    if fc.auto_smoothing != 'NONE':
        # Continuous-acceleration smoothing ties every automatic handle to every key: freeze them all.
        for prop in ("handle_left_type", "handle_right_type"):
            types = np.empty(len(points), np.int32)
            points.foreach_get(prop, types)
            types[:first_after] = HANDLE['FREE']
            points.foreach_set(prop, types)
    else:
        # Automatic handles look at their two neighbours: only the last kept key gets a new one.
        prev.handle_left_type, prev.handle_right_type = 'FREE', 'FREE'
    if xs[first_after - 1] < frame - 1e-6:
        interp = prev.interpolation
        prev_right = None
        if interp == 'BEZIER':
            prev_right, s, left, right = _bezier_split(prev.co, prev.handle_right, nxt.handle_left, nxt.co, frame)
        else:
            s = np.array([frame, fc.evaluate(frame) if interp != 'CONSTANT' else prev.co[1]])
            left = right = s
        for i in reversed(removed):
            points.remove(points[i], fast=True)
        points.insert(frame, float(s[1]), options={'FAST'})
        # Removing and inserting reallocates the keys: look them up again, and set handles last,
        # once the keys' neighbours are final.
        if prev_right is not None:
            points[first_after - 1].handle_right = prev_right
        last = points[first_after]
        last.handle_left_type, last.handle_right_type = 'FREE', 'FREE'
        last.handle_left = left
        last.handle_right = right
        last.interpolation = 'BEZIER' if interp in ('BEZIER', 'LINEAR', 'CONSTANT') else interp
    else:
        for i in reversed(removed):
            points.remove(points[i], fast=True)
        last = points[first_after - 1]
    _shorten_outgoing_handle(last)
    fc.update()


def _shorten_outgoing_handle(kp) -> None:
    co, hr = np.array(kp.co), np.array(kp.handle_right)
    dx = hr[0] - co[0]
    slope = (hr[1] - co[1]) / dx if dx > 1e-9 else 0.0
    kp.handle_right_type = 'FREE'
    kp.handle_right = (co[0] + 1 / 3, co[1] + slope / 3)
    if kp.interpolation not in ('BEZIER', 'LINEAR'):
        kp.interpolation = 'BEZIER'


def add_keys(fc, frames: np.ndarray, values: np.ndarray, interpolation: str = 'BEZIER',
             handle: str = 'AUTO_CLAMPED') -> None:
    """Add keys in one bulk write (frames [K], values [K]) at frames the curve has no key at."""
    points = fc.keyframe_points
    n0, k = len(points), len(frames)
    if k == 0:
        return
    points.add(k)
    co = np.empty(2 * (n0 + k), np.float64)
    points.foreach_get("co", co)
    co[2 * n0::2] = frames
    co[2 * n0 + 1::2] = values
    points.foreach_set("co", co)
    for prop, value in (("interpolation", INTERPOLATION[interpolation]),
                        ("handle_left_type", HANDLE[handle]), ("handle_right_type", HANDLE[handle])):
        arr = np.empty(n0 + k, np.int32)
        points.foreach_get(prop, arr)
        arr[n0:] = value
        points.foreach_set(prop, arr)
    # Handles of the new keys start at (0, 0): place them on the keys before update() recomputes them.
    for prop in ("handle_left", "handle_right"):
        arr = np.empty(2 * (n0 + k), np.float64)
        points.foreach_get(prop, arr)
        arr[2 * n0:] = co[2 * n0:]
        points.foreach_set(prop, arr)
    fc.update()


def replace_after(fc, frame: float, frames: np.ndarray, values: np.ndarray, value_at_frame: float) -> None:
    """The curve keeps its shape up to `frame` and follows (frames, values) after it.

    An empty curve first gets a key at `frame` holding `value_at_frame` (the value it had there).
    """
    if len(fc.keyframe_points) == 0:
        kp = fc.keyframe_points.insert(frame, value_at_frame)
        kp.interpolation = 'BEZIER'
    else:
        cut_after(fc, frame)
    add_keys(fc, frames, values)
