"""When the contact cleanup pins a foot or a hand, by the mode chosen for its limb group (numpy only).

- AUTO: on the frames the network flags the limb in contact, while the limb's forecast position is
  within the cleanup distance of its predicted contact point (the network's threshold, the paper's
  0.3 m, counts a swinging foot near the floor as a contact: it is not pinned);
- ALWAYS: while the limb is within the cleanup distance of any scene point;
- NEVER: not pinned;
- GROUND (feet): while the foot is within the cleanup distance above the surface beneath it, a surface
  within GROUND_BAND of the one the foot stood on at the last observed frame (a step, not a table top).

The modes are named in the settings table (settings.FEET_MODES, HAND_MODES). All positions are world
space in metres. Each run of pinned frames is then held at one point
(contacts.contact_pins), so a pinned foot does not slide.
"""
from __future__ import annotations

import numpy as np

from ...model.ground import surface_beneath

GROUND_BAND = 0.35        # m: how far the surface a foot is pinned to may lie from the one it stood on
BENEATH_RADIUS = 0.1      # m: the surface beneath a foot, horizontally
BENEATH_REACH = 0.25      # m: ... and at most this far above it (a table overhead is not the floor)


def foot_surface(positions: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The height of the scene beneath each foot position [K, 3] (NaN where there is none)."""
    return surface_beneath(positions, points, BENEATH_RADIUS, BENEATH_REACH)


def limb_pins(mode: str, positions: np.ndarray, flags: np.ndarray, contact_points: np.ndarray,
              scene_points: np.ndarray, distance: float, stood_on: float = np.nan) -> tuple[np.ndarray, np.ndarray]:
    """(pinned [K] bool, where [K, 3]) for one limb over the keyed frames.

    positions [K, 3]: the limb's forecast positions; flags [K]: the network's contact flags;
    contact_points [K, 3]: its predicted contact points; scene_points [N, 3]; distance: the cleanup
    distance; stood_on: the height of the surface the foot stood on at the last observed frame (GROUND).
    """
    k = len(positions)
    if mode == "NEVER" or k == 0:
        return np.zeros(k, bool), np.zeros((k, 3))
    if mode == "AUTO":
        near = np.linalg.norm(positions - contact_points, axis=1) <= distance
        return np.asarray(flags, bool) & near, np.asarray(contact_points, float)
    if not len(scene_points):
        return np.zeros(k, bool), np.zeros((k, 3))
    if mode == "ALWAYS":
        d2 = ((positions[:, None] - scene_points[None]) ** 2).sum(-1)
        return np.sqrt(d2.min(axis=1)) <= distance, np.asarray(positions, float)
    if mode == "GROUND":
        height = foot_surface(positions, scene_points)
        on = np.isfinite(height) & (np.abs(height - stood_on) <= GROUND_BAND)
        on &= positions[:, 2] - np.where(np.isfinite(height), height, 0.0) <= distance
        return on, np.asarray(positions, float)
    raise ValueError(f"unknown contact mode {mode!r}")
