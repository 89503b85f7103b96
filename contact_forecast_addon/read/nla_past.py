"""The past of the channels NLA strips animate under the user's action, for a forecast shown over them (bpy).

A forecast is shown through its own action, in place of the user's active action. Where the rig also
has NLA strips, a channel the user's action does not key is animated by the strips in the past; a new
curve in the forecast action would hold its first key over all of that past instead (a walk strip's
root motion: metres). So the evaluated values of the keyed bones' transform channels are read at every
whole frame the strips reach before the forecast, and each new curve starts with them: the past the
user sees stays as it was, with or without the forecast, and after Apply.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .past import set_frame

CHANNELS = (("location", 3), ("rotation_quaternion", 4), ("rotation_euler", 3), ("rotation_axis_angle", 4),
            ("scale", 3))


@dataclass
class ChannelPast:
    """Evaluated transform channels of every pose bone at `frames`: values[prop] [F, B, width]."""
    frames: np.ndarray
    values: dict

    def of(self, obj, path: str, index: int) -> np.ndarray | None:
        """The values [F] of the channel (path, index) of a pose bone; None for other channels."""
        owner, _, prop = path.rpartition(".")
        if prop not in self.values or not owner.startswith("pose.bones["):
            return None
        try:
            bone = obj.pose.bones.find(obj.path_resolve(owner).name)
        except ValueError:
            return None
        return None if bone < 0 else self.values[prop][:, bone, index]


def strips_under_action(obj) -> list:
    """The unmuted NLA strips of `obj` under an active action (none when it has no active action)."""
    ad = obj.animation_data
    if ad is None or ad.action is None:
        return []
    return [s for t in ad.nla_tracks if not t.mute for s in t.strips if not s.mute]


def read_nla_past(context, obj, frame: int) -> ChannelPast | None:
    """The channels' values at each whole frame from where the strips (or the scene) start to `frame`,
    as the rig shows them now; None when no NLA strip lies under an active action. The frame is restored."""
    strips = strips_under_action(obj)
    if not strips:
        return None
    scene = context.scene
    start = max(scene.frame_start, math.floor(min(s.frame_start for s in strips)))
    frames = np.arange(start, frame + 1, dtype=np.float64)
    n = len(obj.pose.bones)
    values = {prop: np.empty((len(frames), n, width)) for prop, width in CHANNELS}
    depsgraph = context.evaluated_depsgraph_get()
    before, subframe = scene.frame_current, scene.frame_subframe
    try:
        for k, f in enumerate(frames):
            set_frame(scene, float(f))
            bones = obj.evaluated_get(depsgraph).pose.bones
            for prop, width in CHANNELS:
                buf = np.empty(n * width, np.float32)
                bones.foreach_get(prop, buf)
                values[prop][k] = buf.reshape(n, width)
    finally:
        scene.frame_set(before, subframe=subframe)
    return ChannelPast(frames, values)
