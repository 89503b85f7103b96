"""The scene beneath the feet (numpy only): the surface under a position, how far a foot must rise to be
on it, and a forecast stood on the scene.

The networks place the body by its past alone, so a forecast foot can end below the floor (on real
motion capture, before this, more than half the forecast frames of the CMU test split had a foot over
1 cm deep). `stand_on_scene` raises the whole body, frame by frame, by as much as its lowest foot joint
is below the scene beneath it: the pose and the path over the ground are left as they are. The add-on's
contact cleanup uses the same functions to lift each foot of the rig by IK on its own leg.
"""
from __future__ import annotations

import numpy as np

FOOT_JOINTS = ("left_ankle", "right_ankle", "left_foot", "right_foot")
BENEATH_RUN = 32             # positions per run of `surface_beneath`
UNDERFOOT_RADIUS = 0.05      # m: the scene points under a foot joint, horizontally
UNDERFOOT_REACH = 0.3        # m: ... at most this far above it (a table top overhead is not the floor)


def foot_indices(skeleton) -> list[int]:
    """The indices of the skeleton's FOOT_JOINTS (those it has)."""
    return [skeleton.index(j) for j in FOOT_JOINTS if j in skeleton.joints]


def surface_beneath(positions: np.ndarray, points: np.ndarray, radius: float, reach: float) -> np.ndarray:
    """The height of the scene beneath each position [K, 3]: the highest of `points` [N, 3] within
    `radius` horizontally and at most `reach` above it (a table overhead is not the floor); NaN where
    there is none. Positions go in runs of BENEATH_RUN (a path's frames lie together), each against the
    points inside its own box grown by `radius`, so a long path over a large scene costs what is near it."""
    out = np.full(len(positions), np.nan)
    if not len(points):
        return out
    for start in range(0, len(positions), BENEATH_RUN):
        run = positions[start:start + BENEATH_RUN]
        lo, hi = run[:, :2].min(axis=0) - radius, run[:, :2].max(axis=0) + radius
        near = points[((points[:, :2] >= lo) & (points[:, :2] <= hi)).all(axis=1)]
        if not len(near):
            continue
        d2 = ((run[:, None, :2] - near[None, :, :2]) ** 2).sum(-1)           # [run, near]
        ok = (d2 <= radius * radius) & (near[None, :, 2] <= run[:, 2:3] + reach)
        height = np.where(ok, near[None, :, 2], -np.inf).max(axis=1)
        out[start:start + len(run)] = np.where(np.isfinite(height), height, np.nan)
    return out


def ground_lift(feet: np.ndarray, points: np.ndarray, radius: float, reach: float,
                floor: float | None = None) -> np.ndarray:
    """How far a foot must rise at each frame so that none of its joints is below the scene beneath it.

    feet [K, F, 3]: the foot's joints (ankle, toe) per frame; points [N, 3] scene points; both in one
    Z-up frame and unit. The surface beneath a joint is the highest point within `radius`
    horizontally and at most `reach` above it, or above `floor` where that is higher (a table
    overhead is not the floor; a foot sunk deep under the floor it stood on still finds that floor).
    Returns [K] >= 0, spread over two frames each way and smoothed, so the lift eases in and out.
    """
    k_count, f_count = feet.shape[:2]
    if not len(points):
        return np.zeros(k_count)
    flat = feet.reshape(-1, 3)
    probe = flat if floor is None else np.c_[flat[:, :2], np.maximum(flat[:, 2], floor)]
    surface = surface_beneath(probe, points, radius, reach)
    depth = np.where(np.isfinite(surface), surface - flat[:, 2], 0.0).reshape(k_count, f_count)
    lift = np.clip(depth, 0.0, None).max(axis=1)
    padded = np.pad(lift, 2, mode="edge")
    spread = np.lib.stride_tricks.sliding_window_view(padded, 5).max(axis=1)
    return np.maximum(np.convolve(np.pad(spread, 2, mode="edge"), np.ones(5) / 5, mode="valid"), lift)


def stand_on_scene(joints: np.ndarray, points: np.ndarray, feet: list[int], radius: float = UNDERFOOT_RADIUS,
                   reach: float = UNDERFOOT_REACH, floors: np.ndarray | None = None) -> np.ndarray:
    """joints [B, T, J, 3] raised at each frame by how far its lowest foot joint (`feet`, indices) is
    below the scene beneath it (`ground_lift` of all of them together); points [B, N, 3], the same
    frame and metres. A frame with no foot below the scene keeps its height. One pass: a body raised
    is not raised again onto a surface that has come within reach (on the validation worlds, a second
    and third pass raised bodies onto step tops their feet were inside and lengthened the path).
    The default surface is the one `model.evaluate` measures depth against. floors [B]: the height of
    the lowest foot joint at the last observed frame, from which the reach also counts (`ground_lift`).
    """
    out = np.array(joints, copy=True)
    for b in range(len(out)):
        lift = ground_lift(out[b][:, feet], points[b], radius, reach, None if floors is None else float(floors[b]))
        out[b, :, :, 2] += lift[:, None].astype(out.dtype)
    return out
