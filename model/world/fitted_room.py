"""A scene fitted around a real clip: its supports (`fitted.py`), a room, the generator's furniture and
clutter where the body never goes, the scene's points and which joint touches which point.

    fit_scene(seq, seed)          ->  the fitted scene (boxes, points, contact labels)
    fitted_pieces(seq, k)         ->  the clip in scene k, cut where a stance foot has no surface

Each seed gives another scene for the same motion: other box extents, room size, walls (some sides
open, some with a door gap), ceiling or open sky, furniture. Walls stand outside the body's swept
area grown by BODY_MARGIN, furniture and clutter (`furniture.furnish`) only on floor the swept area
grown by BODY_MARGIN never covers. Points: the generator's 2 cm surface sampling (`surfaces.py`),
kept within the crop radius of the pelvis path. Labels: a resting foot or hand joint, or a sitting
pelvis and hips (1 cm below the seat drop), within CONTACT_DISTANCE of a point touches that point.

World frame of the clip (metres, Z up, floor at z = 0); the builder works in a room frame whose
interior is [0, W] x [0, D] (the generator's convention), shifted back at the end.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass, replace

import numpy as np

from ..contact import ContactSpec
from ..data.sequence_io import MotionSequence
from .fitted import (
    FEET,
    HIPS,
    PELVIS,
    SEAT_DROP,
    WRISTS,
    Supports,
    fit_supports,
    hand_rests,
    sitting,
    stance,
    true_runs,
    unsupported_stance,
)
from .furniture import furnish
from .scenes import CEILING, FLOOR, WALL, Scene, SceneBuilder
from .surfaces import near_path, nearest_point_index, sample_box_surfaces

BODY_MARGIN = 0.3               # walls and furniture keep this far (xy) from every joint of every frame
ROOM_EXTRA = (0.2, 2.5)         # more floor beyond the swept area on each side, drawn per scene (m)
CONTACT_DISTANCE = 0.05         # a resting joint this close to a scene point touches it (m)
CELL = 0.1                      # swept-area grid (m)
OPEN_SIDE = 0.3                 # chance that a side of the room has no wall
DOOR = 0.35                     # chance of a door gap in a wall
CEILING_CHANCE = 0.6            # chance of a ceiling, where the body leaves room for one
MIN_PIECE = 90                  # frames: a piece shorter than one training window (1 s + 2 s) is dropped
_OBSTACLE = -1                  # kind of the swept-area boxes the furniture avoids (removed afterwards)


@dataclass
class FittedScene:
    """One scene around a clip: world boxes [K, 6], kinds [K], what each box is (`ROLES`, or the
    generator's: "floor", "ceiling", "room wall", "furniture"), points [M, 3], labels [F, 22]."""
    boxes: np.ndarray
    kinds: np.ndarray
    roles: list
    points: np.ndarray
    contact: np.ndarray
    supports: Supports


def swept_rects(joints: np.ndarray, margin: float, lo: np.ndarray, cell: float = CELL) -> list[tuple]:
    """xy rectangles (x0, y0, x1, y1) covering every joint of every frame grown by `margin`, on a grid
    of `cell` from `lo` [2] (rows of cells merged into runs, equal runs of neighbouring rows merged)."""
    xy = joints[..., :2].reshape(-1, 2) - lo
    r = int(np.ceil(margin / cell))
    ij = np.unique(np.floor(xy / cell).astype(int), axis=0)
    n = ij.max(0) + 2 * r + 2
    grid = np.zeros(n, bool)
    for di in range(-r, r + 1):
        for dj in range(-r, r + 1):
            if (max(abs(di) - 1, 0) ** 2 + max(abs(dj) - 1, 0) ** 2) * cell * cell <= margin * margin:
                grid[ij[:, 0] + di + r, ij[:, 1] + dj + r] = True
    rects, prev = [], {}
    for i in range(n[0]):
        runs, d = {}, np.diff(np.r_[0, grid[i].astype(int), 0])
        for a, b in zip(np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]):
            runs[(a, b)] = prev.pop((a, b), i)
        for (a, b), i0 in prev.items():
            rects.append((i0, a, i, b))
        prev = runs
    rects += [(i0, a, n[0], b) for (a, b), i0 in prev.items()]
    return [(lo[0] + (i0 - r) * cell, lo[1] + (a - r) * cell, lo[0] + (i1 - r) * cell, lo[1] + (b - r) * cell)
            for i0, a, i1, b in rects]


def _walls(b: SceneBuilder, top: float):
    """Walls outside the interior [0, W] x [0, D]: some sides open, some with a door gap."""
    rng = b.rng
    t = rng.uniform(0.1, 0.2)
    for side in range(4):
        if rng.random() < OPEN_SIDE:
            continue
        length = b.w if side < 2 else b.d
        cuts = [(0.0 - t, length + t)]
        if rng.random() < DOOR and length > 2.0:
            a = rng.uniform(0.3, length - 1.3)
            cuts = [(-t, a), (a + rng.uniform(0.9, 1.0), length + t)]
        for u0, u1 in cuts:
            if side == 0:
                b.add((u0, -t, 0.0), (u1, 0.0, top), WALL)
            elif side == 1:
                b.add((u0, b.d, 0.0), (u1, b.d + t, top), WALL)
            elif side == 2:
                b.add((-t, u0, 0.0), (0.0, u1, top), WALL)
            else:
                b.add((b.w, u0, 0.0), (b.w + t, u1, top), WALL)


def _room(joints: np.ndarray, supports: Supports, rng: np.random.Generator) -> tuple[SceneBuilder, np.ndarray]:
    """The builder of a room around the clip (room frame) and the room origin in the world [3]."""
    boxes = supports.array()
    xy = np.concatenate([joints[..., :2].reshape(-1, 2), boxes[:, :2], boxes[:, 3:5]])
    extra = rng.uniform(*ROOM_EXTRA, 4)
    lo = xy.min(0) - BODY_MARGIN - extra[:2]
    hi = xy.max(0) + BODY_MARGIN + extra[2:]
    head_room = float(max(joints[..., 2].max(), boxes[:, 5].max(initial=0.0))) + BODY_MARGIN
    has_ceiling = head_room <= 3.4 and rng.random() < CEILING_CHANCE
    ceiling = rng.uniform(max(2.5, head_room), max(3.4, head_room)) if has_ceiling else max(3.4, head_room + 1.0)
    w, d = hi - lo
    b = SceneBuilder(rng, float(w), float(d), float(ceiling))
    b.add((-0.2, -0.2, -0.1), (w + 0.2, d + 0.2, 0.0), FLOOR)
    if has_ceiling:
        b.add((-0.2, -0.2, ceiling), (w + 0.2, d + 0.2, ceiling + 0.1), CEILING)
    _walls(b, ceiling if has_ceiling else rng.uniform(2.2, 3.2))
    return b, np.r_[lo, 0.0]


def contact_labels(joints: np.ndarray, fps: float, points: np.ndarray,
                   distance: float = CONTACT_DISTANCE) -> np.ndarray:
    """[F, 22] int32: the index of the scene point each joint touches, -1 none. A stance foot's ankle and
    foot joints and a resting wrist touch the nearest point within `distance`; a sitting pelvis and hips
    the nearest point within `distance` of the seat surface under them (SEAT_DROP below the lowest)."""
    contact = -np.ones(joints.shape[:2], np.int32)
    feet, hands, seat = stance(joints, fps), hand_rests(joints, fps), sitting(joints, fps)
    asks = [(FEET[s, k], feet[:, s]) for s in range(2) for k in range(2)] + [(WRISTS[s], hands[:, s]) for s in range(2)]
    for j, when in asks:
        if when.any():
            contact[when, j] = nearest_point_index(points, joints[when, j], max_dist=distance)
    if seat.any():
        below = joints[seat][:, [PELVIS, *HIPS]]
        below[..., 2] = below[..., 2].min(1, keepdims=True) - SEAT_DROP
        hit = nearest_point_index(points, below.reshape(-1, 3), max_dist=distance).reshape(-1, 3)
        contact[np.ix_(np.nonzero(seat)[0], [PELVIS, *HIPS])] = hit
    return contact


def fit_scene(seq: MotionSequence, seed, radius: float = ContactSpec.radius) -> FittedScene:
    """A scene fitted around `seq` (SMPL-X 22 joints, world metres, floor at z = 0), drawn from `seed`
    (an int or a sequence of ints for `np.random.default_rng`)."""
    rng = np.random.default_rng(seed)
    joints = np.asarray(seq.joints, float)
    supports = fit_supports(joints, seq.fps, rng)
    b, origin = _room(joints, supports, rng)
    first = len(b.kind)
    for box, kind in zip(supports.boxes, supports.kinds):
        b.add(box[:3] - origin, box[3:] - origin, kind)
    fitted = len(b.kind)
    for x0, y0, x1, y1 in swept_rects(joints - origin, BODY_MARGIN, np.zeros(2)):
        b.add((x0, y0, -1.0), (x1, y1, 10.0), _OBSTACLE)
    furnish(b, (0.0, 0.0, b.w, b.d), 0.0, 0)
    keep = np.array(b.kind) != _OBSTACLE
    lo, hi, kind = np.array(b.lo)[keep], np.array(b.hi)[keep], np.array(b.kind)[keep]
    roles = ["floor" if k == FLOOR else "ceiling" if k == CEILING else "room wall" for k in b.kind[:first]]
    roles += supports.roles + ["furniture"] * (len(kind) - fitted)
    scene = Scene(scene_id=seq.scene_id, size=np.array((b.w, b.d)), ceiling=b.ceiling, lo=lo, hi=hi, kind=kind)
    root = joints[:, 0] - origin
    points = sample_box_surfaces(scene, rng, root.min(0) - radius - 0.3, root.max(0) + radius + 0.3)
    centres = np.unique(np.round(root / 0.2), axis=0) * 0.2
    points = (points[near_path(points, centres, radius + 0.18)] + origin).astype(np.float32)
    boxes = np.concatenate([lo, hi], 1) + np.r_[origin, origin]
    return FittedScene(boxes=boxes, kinds=kind, roles=roles, points=points,
                       contact=contact_labels(joints, seq.fps, points), supports=supports)


def fitted_sequence(seq: MotionSequence, k: int, seed: int = 0) -> tuple[MotionSequence, FittedScene]:
    """Variant k of a clip in a fitted scene: named `<clip>_s<k>`, scene_id the clip's (splits stay by clip)."""
    fit = fit_scene(seq, [seed, zlib.crc32(seq.name.encode()), k])
    out = MotionSequence(joints=seq.joints, scene_points=fit.points, skeleton=seq.skeleton, fps=seq.fps,
                         scene_id=seq.scene_id, name=f"{seq.name}_s{k}", contact_joint_point=fit.contact,
                         behaviour=seq.behaviour, behaviour_names=seq.behaviour_names,
                         solid_boxes=fit.boxes.astype(np.float32), solid_kinds=fit.kinds.astype(np.int8))
    return out, fit


def supported_runs(joints: np.ndarray, fps: float, tops: np.ndarray, min_frames: int = MIN_PIECE,
                   start: int = 0) -> list[tuple[int, int]]:
    """(start, end) of the pieces of `joints` at least `min_frames` long in which every stance foot
    (stance judged on the piece itself) rests within SUPPORT_GAP of a top of `tops` [K, 6] under it."""
    miss = unsupported_stance(joints, fps, tops)
    if not miss.any():
        return [(start, start + len(joints))] if len(joints) >= min_frames else []
    return [r for a, b in true_runs(~miss) if b - a >= min_frames
            for r in supported_runs(joints[a:b], fps, tops, min_frames, start + a)]


def fitted_pieces(seq: MotionSequence, k: int, seed: int = 0,
                  min_frames: int = MIN_PIECE) -> tuple[list[MotionSequence], FittedScene]:
    """Variant k of a clip in a fitted scene, cut into the pieces where every stance foot rests on a fitted
    surface (`supported_runs`): one piece `<clip>_s<k>` when nothing is cut, else `<clip>_s<k>p<j>`."""
    whole, fit = fitted_sequence(seq, k, seed)
    runs = supported_runs(np.asarray(seq.joints, float), seq.fps, fit.boxes[fit.kinds != CEILING],
                          min(min_frames, seq.frames))
    if runs == [(0, seq.frames)]:
        return [whole], fit
    return [replace(whole, joints=seq.joints[a:b], name=f"{whole.name}p{j}", contact_joint_point=fit.contact[a:b],
                    behaviour=None if seq.behaviour is None else seq.behaviour[a:b])
            for j, (a, b) in enumerate(runs)], fit
