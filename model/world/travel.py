"""Travel: walks that go on, through large rooms, corridors and open ground.

The activity story (`story.py`) walks between things to do in a home-sized scene, so nearly every
walk ends at a target within a few metres: windows of it slow down. People mostly keep going. A travel
sequence is one long walk through a large space — a hall (14-26 x 10-18 m), a corridor (2.4-4 m wide,
20-40 m long) or open ground (24-60 m square) — by way of waypoints that bend the way by at most 60
degrees where the space allows (a turn back, on the spot, where it does not), at one preferred speed:
walking (0.5-1.7 m/s), jogging (1.7-2.6) or running (2.6-4, open ground only), fitted to the legs and
never above a Froude number of 1.7; above a Froude number of 0.3 `walking.walk` runs, with a
flight phase. It slows only in sharp turns, and about one sequence in four pauses for 0.5-2 s before
going on. The sequence is a stretch of that walk that starts once the body is up to speed.

Times are frames at 30 fps; positions world (Z up, metres).
"""
from __future__ import annotations

import numpy as np

from .activities import stance_at
from .behaviours import idle, walk_segment
from .character import Body
from .furniture import furnish
from .locomotion import Gait
from .occupancy import level_grids
from .paths import plan_route
from .scenes import CEILING, CLUTTER, FLOOR, WALL, Scene, SceneBuilder
from .timeline import Motion, Timeline, crop

KINDS = ("hall", "corridor", "open")
PACES = ((0.55, (0.5, 1.7)), (0.2, (1.7, 2.6)), (0.25, (2.6, 4.0)))   # (share, m/s): walk, jog, run
MAX_FROUDE = 1.7               # v^2 / (g leg): no faster than this (4 m/s for a 0.96 m leg, 3.4 for 0.7 m)
PAUSE_SHARE = 0.25             # sequences with a pause in the middle
LEAD_IN = 1.0                  # seconds walked at full speed before the kept stretch starts


def travel_scene(rng: np.random.Generator, scene_id: str = "travel", speed: float = 1.3) -> Scene:
    """A large space to walk through at `speed`: a hall with furniture along its walls, a corridor, or
    open ground with a few things standing about (the only space for a run: 30-60 m across)."""
    kinds = KINDS if speed < 1.7 else ("hall", "open") if speed < 2.6 else ("open",)
    kind = kinds[int(rng.integers(len(kinds)))]
    if kind == "hall":
        w, d = rng.uniform(14, 26), rng.uniform(10, 18)
    elif kind == "corridor":
        w, d = rng.uniform(20, 40), rng.uniform(2.4, 4.0)
    else:
        w = d = rng.uniform(30, 60) if speed >= 2.6 else rng.uniform(24, 40)
    ceiling = rng.uniform(2.8, 4.0)
    b = SceneBuilder(rng, w, d, ceiling)
    t = 0.15
    b.add((-t, -t, -0.1), (w + t, d + t, 0.0), FLOOR)
    if kind != "open":
        b.add((-t, -t, ceiling), (w + t, d + t, ceiling + 0.1), CEILING)
        for lo, hi in (((-t, -t, 0), (0, d + t, ceiling)), ((w, -t, 0), (w + t, d + t, ceiling)),
                       ((0, -t, 0), (w, 0, ceiling)), ((0, d, 0), (w, d + t, ceiling))):
            b.add(lo, hi, WALL)
    if kind == "hall":
        for _ in range(int(rng.integers(2, 5))):         # furniture in a few corners of the hall
            x0, y0 = rng.uniform(0, w - 4), rng.choice([0.0, d - 3.0])
            furnish(b, (x0, y0, x0 + 4, y0 + 3), 0.0, 0, area_scale=0.6)
    elif kind == "open":
        for _ in range(int(rng.integers(3, 9))):         # crates, bins, posts, far apart
            sx, sy, sz = rng.uniform(0.3, 1.2), rng.uniform(0.3, 1.2), rng.uniform(0.4, 1.4)
            x, y = rng.uniform(1, w - 1 - sx), rng.uniform(1, d - 1 - sy)
            if b.footprint_free(x, y, x + sx, y + sy, 0, sz, gap=1.0):
                b.add((x, y, 0), (x + sx, y + sy, sz), CLUTTER)
    scene = Scene(scene_id=scene_id, size=np.array((w, d)), ceiling=ceiling, lo=np.array(b.lo),
                  hi=np.array(b.hi), kind=np.array(b.kind))
    scene.levels = [level_grids(scene, 0.0)]
    return scene


def _free_spot(scene: Scene, rng, near=None, heading=None, reach=(6.0, 16.0), bend=np.pi / 3):
    """A free floor spot `reach` metres from `near` (anywhere when None), within `bend` of `heading`
    when given, so the way curves gently on (None when none is found)."""
    free = np.argwhere(scene.levels[0].coarse)
    if not len(free):
        return None
    cell = scene.size / np.array(scene.levels[0].coarse.shape)
    for _ in range(60):
        xy = (free[int(rng.integers(len(free)))] + 0.5) * cell
        if near is None:
            return xy
        d = xy - near
        if not reach[0] <= np.linalg.norm(d) <= reach[1]:
            continue
        if heading is None or abs((np.arctan2(d[1], d[0]) - heading + np.pi) % (2 * np.pi) - np.pi) <= bend:
            return xy
    return None


def _waypoints(scene: Scene, rng, here, heading, length: float) -> list[np.ndarray]:
    """Waypoints for a walk of about `length` metres from `here`: each within 60 degrees of the way so
    far, where the space allows; a turn back (on the spot, where the way doubles back) only where it
    does not (a corridor's end, the edge of the ground)."""
    via, walked, p = [], 0.0, np.asarray(here, float)
    while walked < length and len(via) < 16:
        q = _free_spot(scene, rng, p, heading) if heading is not None else None
        if q is None:
            q = _free_spot(scene, rng, p, reach=(4.0, 16.0))
        if q is None:
            break
        walked += float(np.linalg.norm(q - p))
        heading = float(np.arctan2(*(q - p)[::-1]))
        via.append(q)
        p = q
    return via


def travel_speed(rng: np.random.Generator) -> float:
    """A preferred speed (m/s) of a travel scene: walking, jogging or running (PACES), for a 0.85 m leg;
    `travel` fits it to the body's legs."""
    shares = np.array([share for share, _ in PACES])
    _, (lo, hi) = PACES[int(rng.choice(len(PACES), p=shares / shares.sum()))]
    return float(rng.uniform(lo, hi))


def body_speed(body: Body, speed: float) -> float:
    """`speed` for this body: shorter legs go slower (dynamic similarity), and never above MAX_FROUDE."""
    leg = float(body.leg_length.mean())
    return min(speed * float(np.clip(np.sqrt(leg / 0.85), 0.85, 1.0)), float(np.sqrt(MAX_FROUDE * 9.81 * leg)))


def travel(body: Body, gait: Gait, scene: Scene, rng: np.random.Generator, frames: int, speed: float) -> Motion:
    """A motion of exactly `frames` frames: one long walk through the scene at `speed` (see the module
    doc; `travel_speed` draws one, `travel_scene` a space for it)."""
    speed = body_speed(body, speed)
    lead = int((LEAD_IN + speed / gait.accel) * 30)                   # up to speed, then a second more
    need = speed * (frames + lead) / 30.0 * 1.25 + 3.0                # metres of walking wanted
    pause = rng.random() < PAUSE_SHARE
    start = _free_spot(scene, rng)
    tl = Timeline(body, scene, stance_at(body, gait, scene, 0, start, float(rng.uniform(-np.pi, np.pi))))
    legs = 2 if pause else 1
    for leg in range(legs):
        route, here = None, tl.state.pelvis[:2]
        for _ in range(20):                               # waypoints until the walk is long enough
            via = _waypoints(scene, rng, here, tl.state.yaw, need / legs)
            if not via:
                continue
            route = plan_route(scene, here, 0, via[-1], 0, rng, via=via[:-1] or None,
                               cut_max=float(rng.uniform(1.5, 4.0)))
            if route is not None:
                break
        if route is None:
            break
        seg, end = walk_segment(body, gait, scene, tl.state, route, speed, None, rng)
        tl.add(seg, end, blend=int(rng.integers(9, 16)))
        if leg + 1 < legs:
            seg, end = idle(body, gait, tl.state, rng, float(rng.uniform(0.5, 2.0)), scene)
            tl.add(seg, end)
    if tl.n < lead + frames:                              # a short way (a small free area): stand at its end
        seg, end = idle(body, gait, tl.state, rng, (lead + frames - tl.n) / 30.0 + 0.5, scene)
        tl.add(seg, end)
    return crop(tl.finish(lead + frames), lead, frames)
