"""Surfaces fitted under a captured body: what a real clip's feet, pelvis and hands rest on.

A motion-capture clip has no scene (the CMU playground's climbing frame, subject 03's uneven terrain
were never scanned), but its body says where the surfaces were, in the spirit of scene synthesis from
motion (SUMMON, MIME): a foot that stays still stands on something at its height; a pelvis that rests
still with the thighs near level sits on something just under it; a hand that rests still away from
the trunk leans on a table top, presses a wall or grips a bar. `fit_supports` turns each rest into a
box that touches the body there and holds no joint of any frame more than 1 cm inside; then every box
grows (sizes drawn from the generator passed in, so each seed gives other extents) as far as it stays
clear of the body. `fitted_room.py` builds the room, the furniture, the points and the labels around them.

Joints [F, 22, 3] metres, world frame, Z up, floor at z = 0 (the lowest level the feet rest on).
Boxes [K, 6] (xmin, ymin, zmin, xmax, ymax, zmax); kinds from `scenes.KIND_NAMES`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..skeleton import SMPLX22
from .scenes import FURNITURE, PLATFORM, STEP_BOX, WALL, surface_height

J = SMPLX22.index
FEET = np.array([[J("left_ankle"), J("left_foot")], [J("right_ankle"), J("right_foot")]])
HIPS = np.array([J("left_hip"), J("right_hip")])
KNEES = np.array([J("left_knee"), J("right_knee")])
WRISTS = np.array([J("left_wrist"), J("right_wrist")])
ELBOWS = np.array([J("left_elbow"), J("right_elbow")])
SHOULDERS = np.array([J("left_shoulder"), J("right_shoulder")])
PELVIS, NECK, HEAD, CHEST = J("pelvis"), J("neck"), J("head"), J("spine3")

STILL_SPEED = 0.1           # m/s: a joint slower than this...
STILL_FRAMES = 3            # ...for at least this many frames rests (a foot: is in stance)
FLOOR_BAND = 0.02           # a foot resting at most this high stands on the floor
SUPPORT_GAP = 0.02          # a stance foot is supported when a fitted surface is at most this far
MERGE_DZ = 0.015            # rests this close in height share one box
FOOT_PAD = 0.04             # the sole reaches this far beyond the ankle and foot joints
SEAT_DROP = 0.085           # hip joints above the seat surface when sitting
SIT_SECONDS = 0.5           # the pelvis rests this long to sit
THIGH_LEVEL = 0.7           # sitting: the pelvis is less than this x the thigh length above the knees
HAND_SECONDS = 0.33         # a hand rests this long to lean on something
TRUNK_AWAY = 0.3            # ...at least this far from the pelvis-neck line (not on the body itself)
HAND_GAP = 0.03             # wrist joint to the surface the palm touches
PENETRATION = 0.01          # a joint may be this far inside a box's touched face
CLEARANCE = 0.05            # a growing box keeps this far from every joint below its touched face
SLABS = (None, 0.12, 0.05, 0.025)   # a box down to the floor, else a slab this thick (a joint passes under it)
STEP = 0.05                 # growth step (m)
SIZES = {"step": (0.35, 1.2), "platform": (0.8, 2.4), "seat": (0.45, 1.4), "table": (0.6, 1.6),
         "wall": (0.8, 3.0), "bar": (0.8, 2.5)}    # drawn extent per side pair, m
ROLES = tuple(SIZES)


@dataclass
class Supports:
    """The fitted boxes: [K, 6] world boxes, their kinds and what each is for (a `ROLES` name)."""
    boxes: list = field(default_factory=list)
    kinds: list = field(default_factory=list)
    roles: list = field(default_factory=list)
    unsupported: int = 0            # rests no box could be fitted to (the body passes through every try)

    def array(self) -> np.ndarray:
        return np.array(self.boxes, float).reshape(-1, 6)

    def count(self, role: str) -> int:
        return sum(r == role for r in self.roles)


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) of each run of True in a 1-D mask, end exclusive."""
    d = np.diff(np.r_[0, np.asarray(mask, int), 0])
    return list(zip(np.nonzero(d == 1)[0].tolist(), np.nonzero(d == -1)[0].tolist()))


def long_runs(mask: np.ndarray, frames: int) -> np.ndarray:
    """mask [F, ...] with only the runs (along frames) of at least `frames` kept."""
    flat = np.asarray(mask, bool).reshape(len(mask), -1)
    out = np.zeros_like(flat)
    for c in range(flat.shape[1]):
        for a, b in true_runs(flat[:, c]):
            out[a:b, c] = b - a >= frames
    return out.reshape(np.shape(mask))


def speed(p: np.ndarray, fps: float) -> np.ndarray:
    """[F, ...] m/s of points p [F, ..., 3]."""
    return np.linalg.norm(np.gradient(p, axis=0), axis=-1) * fps if len(p) > 1 else np.zeros(p.shape[:-1])


def sole(joints: np.ndarray) -> np.ndarray:
    """[F, 2, 3]: the lower of each foot's ankle and foot joints (left, right): where it rests."""
    feet = joints[:, FEET]                                             # [F, 2, 2, 3]
    k = feet[..., 2].argmin(-1)
    return np.take_along_axis(feet, k[..., None, None], 2)[:, :, 0]


def stance(joints: np.ndarray, fps: float) -> np.ndarray:
    """[F, 2] bool: the foot (its ankle and foot joints both) slower than 0.1 m/s for at least 3 frames."""
    return long_runs(speed(joints[:, FEET], fps).max(-1) < STILL_SPEED, STILL_FRAMES)


def sitting(joints: np.ndarray, fps: float) -> np.ndarray:
    """[F] bool: the pelvis still for half a second with the thighs near level (knees nearly as high)."""
    thigh = np.median(np.linalg.norm(joints[:, HIPS] - joints[:, KNEES], axis=-1))
    low = joints[:, PELVIS, 2] - joints[:, KNEES, 2].mean(1) < THIGH_LEVEL * thigh
    return long_runs((speed(joints[:, PELVIS], fps) < STILL_SPEED) & low, int(round(SIT_SECONDS * fps)))


def hand_rests(joints: np.ndarray, fps: float) -> np.ndarray:
    """[F, 2] bool: a wrist still for a third of a second, away from the trunk (not on the body)."""
    w, a, b = joints[:, WRISTS], joints[:, [PELVIS]], joints[:, [NECK]]
    t = np.clip(((w - a) * (b - a)).sum(-1) / np.maximum(((b - a) ** 2).sum(-1), 1e-9), 0, 1)
    away = np.linalg.norm(w - (a + t[..., None] * (b - a)), axis=-1) > TRUNK_AWAY
    return long_runs((speed(w, fps) < STILL_SPEED) & away, int(round(HAND_SECONDS * fps)))


def box_distance(p: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """[...] distance from points p [..., 3] to the nearest box [K, 6] (0 inside one); inf without boxes."""
    p = np.asarray(p, float)
    if len(boxes) == 0:
        return np.full(p.shape[:-1], np.inf)
    gap = np.maximum(np.maximum(boxes[:, :3] - p[..., None, :], p[..., None, :] - boxes[:, 3:]), 0.0)
    return np.linalg.norm(gap, axis=-1).min(-1)


def unsupported_stance(joints: np.ndarray, fps: float, tops: np.ndarray) -> np.ndarray:
    """[F] bool: a stance foot whose sole is more than SUPPORT_GAP above or below the highest top of
    `tops` [K, 6] under it (tops up to SUPPORT_GAP above the sole count; the floor is at 0): a rest that
    contradicts another (the same spot 4-5 cm higher on a later visit, a foot paused over the floor
    where the other foot slides), which no box fits with the other."""
    low = sole(np.asarray(joints, float))
    under = surface_height(np.asarray(tops, float).reshape(-1, 6), low[..., :2], low[..., 2] + SUPPORT_GAP - 0.05)
    return (stance(joints, fps) & (np.abs(low[..., 2] - under) > SUPPORT_GAP)).any(1)


class _Fitter:
    """The boxes being fitted, and the body they must stay clear of (every joint of every frame)."""

    def __init__(self, joints: np.ndarray, rng: np.random.Generator):
        p = joints.reshape(-1, 3).astype(float)
        order = np.argsort(p[:, 0])
        self.pts, self.xs, self.rng = p[order], p[order, 0], rng
        self.out = Supports()

    def place(self, lo2, hi2, top, pads=(FOOT_PAD, 0.0), highest=None):
        """The first clear box under a rest: xy rect [lo2, hi2] grown by a pad, top at `top`, down to the
        floor or as a slab. A joint just under the top (the same foot a moment before, sinking in) lowers
        it, as long as the rest's `highest` point stays within 2 cm. None when the body passes through
        every one."""
        highest = top if highest is None else highest
        for pad in pads:
            for slab in SLABS:
                z = top
                while True:
                    lo = np.r_[np.asarray(lo2) - pad, 0.0 if slab is None else z - slab]
                    hi = np.r_[np.asarray(hi2) + pad, z]
                    if lo[2] >= hi[2]:
                        break
                    under = self.inside(lo, hi, (2, 1))
                    if len(under) == 0:
                        return lo, hi
                    z = float(under[:, 2].min()) - 1e-3
                    if highest - z > 2 * PENETRATION:
                        break
        return None

    def inside(self, lo, hi, face, pad_lo=0.0, pad_hi=0.0) -> np.ndarray:
        """The joints [n, 3] inside box [lo - pad_lo, hi + pad_hi], its touched face (axis, side) let in by 1 cm."""
        a, b = lo - pad_lo, hi + pad_hi
        axis, side = face
        if side > 0:
            b[axis] = hi[axis] - PENETRATION
        else:
            a[axis] = lo[axis] + PENETRATION
        if lo[2] <= 0.0:
            a[2] = max(a[2], 0.0)               # what is under the floor is the floor's business
        i, k = np.searchsorted(self.xs, a[0]), np.searchsorted(self.xs, b[0], "right")
        q = self.pts[i:k]
        return q[np.all((q > a) & (q < b), 1)]

    def blocked(self, lo, hi, face, pad_lo=0.0, pad_hi=0.0) -> bool:
        return len(self.inside(lo, hi, face, pad_lo, pad_hi)) > 0

    def grow(self, lo, hi, face, role, axes=(0, 1)) -> tuple[np.ndarray, np.ndarray]:
        """Push the box's sides out one step at a time, in random order, up to a drawn size, each side
        while the new strip keeps CLEARANCE from the body (the touched face never moves)."""
        lo, hi = lo.copy(), hi.copy()
        size = self.rng.uniform(*SIZES[role], 3)
        open_sides = [(ax, s) for ax in axes for s in (-1, 1) if (ax, s) != face and not (ax == 2 and s < 0
                                                                                            and lo[2] <= 0)]
        while open_sides:
            for k in self.rng.permutation(len(open_sides)):
                ax, s = open_sides[k]
                if hi[ax] - lo[ax] >= size[ax] or (ax == 2 and s < 0 and lo[2] <= 0):
                    open_sides[k] = None
                    continue
                slo, shi = lo.copy(), hi.copy()
                if s > 0:
                    slo[ax], shi[ax] = hi[ax], hi[ax] + STEP
                else:
                    slo[ax], shi[ax] = max(lo[ax] - STEP, 0.0 if ax == 2 else -np.inf), lo[ax]
                pad_lo, pad_hi = np.full(3, CLEARANCE), np.full(3, CLEARANCE)
                (pad_lo if s > 0 else pad_hi)[ax] = 0.0          # the side against the box itself
                if self.blocked(slo, shi, face, pad_lo, pad_hi):
                    open_sides[k] = None
                else:
                    lo, hi = np.minimum(lo, slo), np.maximum(hi, shi)
            open_sides = [s for s in open_sides if s is not None]
        return lo, hi

    def add(self, lo, hi, kind, role):
        self.out.boxes.append(np.r_[lo, hi])
        self.out.kinds.append(kind)
        self.out.roles.append(role)

    def surface_under(self, xy, z, below) -> bool:
        """Is there a fitted top under xy between `below` and z?"""
        for b in self.out.boxes:
            if b[0] <= xy[0] <= b[3] and b[1] <= xy[1] <= b[4] and below <= b[5] <= z:
                return True
        return False


def level_pieces(z: np.ndarray, spread: float = 2 * PENETRATION) -> list[tuple[int, int]]:
    """(start, end) pieces of a run of heights z [n] each spanning at most `spread` (a foot that sinks
    or rises while it rests stands on a new level)."""
    pieces, a, lo, hi = [], 0, z[0], z[0]
    for i in range(1, len(z)):
        lo, hi = min(lo, z[i]), max(hi, z[i])
        if hi - lo > spread:
            pieces.append((a, i))
            a, lo, hi = i, z[i], z[i]
    return pieces + [(a, len(z))]


def _feet(f: _Fitter, joints, fps):
    """A box under every stance run resting above the floor; runs at one height close together share one
    (its top the lowest of their heights, none of them more than 2 cm above it)."""
    low, still = sole(joints), stance(joints, fps)
    cores = []                                          # [lo(3), hi(3), highest rest] before growth
    for side in range(2):
        for a0, b0 in true_runs(still[:, side]):
            for a, b in level_pieces(low[a0:b0, side, 2]):
                a, b = a0 + a, a0 + b
                z = low[a:b, side, 2]
                if z.max() <= FLOOR_BAND:
                    continue
                xy = joints[a:b, FEET[side], :2].reshape(-1, 2)
                if not any(_merge(f, c, xy, z) for c in cores):
                    box = f.place(xy.min(0), xy.max(0), float(z.min()), highest=float(z.max()))
                    if box is None:                 # a rung under the sole alone
                        rest = low[a:b, side, :2]
                        box = f.place(rest.min(0), rest.max(0), float(z.min()), (0.015,), float(z.max()))
                    if box is None:
                        f.out.unsupported += 1
                    else:
                        cores.append([*box, float(z.max())])
    for lo, hi, _ in cores:
        role = "step" if hi[2] < 0.45 else "platform"
        lo, hi = f.grow(lo, hi, (2, 1), role)
        f.add(lo, hi, STEP_BOX if role == "step" else PLATFORM, role)


def _merge(f: _Fitter, core, xy, z) -> bool:
    """Widen a core box over one more rest (xy [n, 2], heights z [n]) when they are at one level, close
    together, and the widened box stays clear of the body."""
    lo, hi, top_rest = core
    new_top, new_rest = min(hi[2], float(z.min())), max(top_rest, float(z.max()))
    if new_rest - new_top > 2 * PENETRATION or np.any(np.maximum(xy.min(0), lo[:2]) - np.minimum(
            xy.max(0), hi[:2]) > 0.5):
        return False
    box = f.place(np.minimum(xy.min(0) - FOOT_PAD, lo[:2]), np.maximum(xy.max(0) + FOOT_PAD, hi[:2]), new_top,
                  pads=(0.0,), highest=new_rest)
    if box is None or (box[0][2] <= 0) != (lo[2] <= 0):
        return False
    core[:] = [*box, new_rest]
    return True


def _seats(f: _Fitter, joints, fps):
    """A seat under every sitting run whose pelvis no fitted top already carries."""
    for a, b in true_runs(sitting(joints, fps)):
        seat = joints[a:b][:, [PELVIS, *HIPS]]
        top = float(seat[..., 2].min()) - SEAT_DROP
        centre = seat[:, 0].mean(0)
        if top <= FLOOR_BAND or f.surface_under(centre[:2], centre[2] - 0.03, top - 0.02):
            continue
        box = f.place(seat[..., :2].reshape(-1, 2).min(0), seat[..., :2].reshape(-1, 2).max(0), top,
                      pads=(0.06, 0.02, 0.0))
        if box is None:
            f.out.unsupported += 1
            continue
        f.add(*f.grow(*box, (2, 1), "seat"), FURNITURE, "seat")


def _hands(f: _Fitter, joints, fps):
    """A bar over a hand held above the head, a table top under a hand whose forearm points down, else a
    wall face beside it; none where a fitted surface is already in reach."""
    rests = hand_rests(joints, fps)
    for side in range(2):
        for a, b in true_runs(rests[:, side]):
            w = joints[a:b, WRISTS[side]]
            c = np.median(w, 0)
            if c[2] <= HAND_GAP + 0.02 or box_distance(c, f.out.array()) <= HAND_GAP + 0.02:
                continue
            if c[2] > np.median(joints[a:b, HEAD, 2]):
                line = np.abs(np.median(joints[a:b, SHOULDERS[0]] - joints[a:b, SHOULDERS[1]], 0)[:2])
                ax = int(np.argmax(line))
                lo = np.array((c[0] - 0.02, c[1] - 0.02, w[:, 2].max() + 0.02))
                hi = lo + 0.04
                face, role, kind, axes = (2, -1), "bar", FURNITURE, (ax,)
            elif np.median(joints[a:b, ELBOWS[side], 2] - w[:, 2]) > 0.5 * np.median(np.linalg.norm(
                    joints[a:b, ELBOWS[side]] - w, axis=-1)):              # the forearm points down: a top
                top = float(w[:, 2].min()) - HAND_GAP
                box = f.place(w[:, :2].min(0), w[:, :2].max(0), top, pads=(0.04, 0.0))
                if box is None:
                    f.out.unsupported += 1
                    continue
                (lo, hi), face, role, kind, axes = box, (2, 1), "table", FURNITURE, (0, 1)
            else:
                out = c[:2] - np.median(joints[a:b, CHEST, :2], 0)
                ax = int(np.argmax(np.abs(out)))
                s = 1 if out[ax] > 0 else -1
                lo, hi = np.r_[w.min(0) - 0.05], np.r_[w.max(0) + 0.05]
                plane = (w[:, ax].max() if s > 0 else w[:, ax].min()) + s * HAND_GAP
                lo[ax], hi[ax] = (plane, plane + 0.12) if s > 0 else (plane - 0.12, plane)
                face, role, kind, axes = (ax, -s), "wall", WALL, (1 - ax, 2)
            if f.blocked(lo, hi, face):
                f.out.unsupported += 1
                continue
            f.add(*f.grow(lo, hi, face, role, axes), kind, role)


def fit_supports(joints: np.ndarray, fps: float, rng: np.random.Generator) -> Supports:
    """The boxes a clip's body rests on, above the floor (the floor itself is not among them):
    under stance feet, under sitting pelvises, at resting hands. joints [F, 22, 3] world metres."""
    f = _Fitter(np.asarray(joints, float), rng)
    joints = np.asarray(joints, float)
    _feet(f, joints, fps)
    _seats(f, joints, fps)
    _hands(f, joints, fps)
    return f.out
