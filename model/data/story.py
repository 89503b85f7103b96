"""What a character does in a scene: a random string of activities, walked between.

Activities: sit on a seat, touch or lean on a wall / table / cabinet, step onto a box, idle, or
wander to a random spot; the target is on another level about half the time, so the walk there
takes the stairs. Each walk has its own speed (0.5-1.8 m/s) and curve style.
"""
from __future__ import annotations

import numpy as np

from .behaviours import (direction, idle, plan_sit, plan_step, plan_touch, sit, step_up, touch,
                         walk_segment)
from .character import Body
from .feet import NEVER, Plant
from .locomotion import Gait, Stance, foot_target
from .paths import plan_route
from .scenes import Scene
from .timeline import TAG, TAGS, Motion, Timeline, crop

ACTIVITIES = ("sit", "touch", "step", "idle", "wander", "stairs")
_WEIGHTS = np.array([1.0, 1.0, 0.9, 0.9, 0.2, 1.1])


def _random_free(scene: Scene, level: int, rng) -> np.ndarray | None:
    cells = np.argwhere(scene.levels[level].free)
    if len(cells) == 0:
        return None
    c = cells[rng.integers(0, len(cells))]
    return (c + rng.random(2)) * 0.05


def standing_start(body: Body, gait: Gait, scene: Scene, rng) -> Stance:
    """Standing still somewhere free, facing anywhere."""
    level = 0 if (len(scene.levels) == 1 or rng.random() < 0.65) else int(rng.integers(1, len(scene.levels)))
    xy = _random_free(scene, level, rng)
    if xy is None:
        level, xy = 0, _random_free(scene, 0, rng)
    yaw = float(rng.uniform(-np.pi, np.pi))
    z = scene.levels[level].z
    lat = np.array((-np.sin(yaw), np.cos(yaw)))
    feet = []
    for side in range(2):
        fy = yaw + gait.toe_out * (1 - 2 * side)
        toe = foot_target(body, side, xy + lat * gait.foot_sep * (1 - 2 * side), fy, z)
        feet.append(Plant(side=side, land=-NEVER, lift=NEVER, toe=toe, yaw=fy, ground=z))
    return Stance(pelvis=np.r_[xy, z + body.pelvis_height], yaw=yaw, level=level, feet=feet)


def _nearby_first(rng, here, points, count):
    """Indices of up to `count` candidates, drawn without replacement, nearer ones likelier
    (keeps walks short so a sequence holds several activities)."""
    if len(points) == 0:
        return []
    d = np.linalg.norm(np.asarray(points)[:, :2] - here, axis=1)
    w = np.exp(-d / 1.0) + 1e-9
    return list(rng.choice(len(points), size=min(count, len(points)), replace=False, p=w / w.sum()))


def _stance_at(body, gait, scene, level, xy, yaw) -> Stance:
    z = scene.levels[level].z
    lat = np.array((-np.sin(yaw), np.cos(yaw)))
    feet = []
    for side in range(2):
        fy = yaw + gait.toe_out * (1 - 2 * side)
        toe = foot_target(body, side, xy + lat * gait.foot_sep * (1 - 2 * side), fy, z)
        feet.append(Plant(side=side, land=-NEVER, lift=NEVER, toe=toe, yaw=fy, ground=z))
    return Stance(pelvis=np.r_[xy, z + body.pelvis_height], yaw=float(yaw), level=level, feet=feet)


def _start_at_activity(body, gait, scene, rng, kind):
    """(Stance, perform) standing ready at a random affordance of this kind, or None."""
    if kind == "sit":
        for i in rng.permutation(len(scene.seats))[:4]:
            plan = plan_sit(body, gait, scene, scene.seats[i], rng)
            if plan is not None and scene.is_free(plan.seat.level, plan.stand_xy + direction(plan.seat.yaw) * 0.7):
                st = _stance_at(body, gait, scene, plan.seat.level, plan.stand_xy, plan.seat.yaw)
                st.exit = plan.stand_xy + direction(plan.seat.yaw) * 0.7
                return st, lambda tl: [sit(body, gait, tl.state, plan, rng)]
    elif kind == "touch":
        for i in rng.permutation(len(scene.touches))[:5]:
            plan = plan_touch(body, gait, scene, scene.touches[i], rng)
            if plan is not None:
                st = _stance_at(body, gait, scene, plan.spot.level, plan.stand_xy, plan.yaw)
                st.exit = plan.stand_xy + plan.spot.side * 0.5
                return st, lambda tl: [touch(body, gait, tl.state, plan, rng)]
    elif kind == "stairs" and scene.flights:
        # A little way before either end of a flight, facing roughly towards it.
        fl = scene.flights[int(rng.integers(0, len(scene.flights)))]
        up = rng.random() < 0.5
        level = fl.lower if up else fl.upper
        travel = fl.axis if up else -fl.axis
        for _ in range(6):
            xy = fl.landing(not up) - travel * rng.uniform(0.6, 2.0) + np.array(
                (-travel[1], travel[0])) * rng.uniform(-0.8, 0.8)
            if scene.is_free(level, xy):
                yaw = float(np.arctan2(travel[1], travel[0]) + rng.uniform(-1.5, 1.5))
                return _stance_at(body, gait, scene, level, xy, yaw), lambda tl: []
    elif kind == "step":
        for i in rng.permutation(len(scene.steps))[:4]:
            plan = plan_step(body, gait, scene.steps[i], rng)
            if plan is not None and scene.is_free(plan.step.level, plan.stand_xy + plan.step.normal * 0.55):
                st = _stance_at(body, gait, scene, plan.step.level, plan.stand_xy, plan.yaw)
                st.exit = plan.stand_xy + plan.step.normal * 0.55
                return st, lambda tl: step_up(body, gait, scene, tl.state, plan, rng)
    return None


MAX_ROUTE = 6.0      # metres; longer routes are declined for a nearer target when one exists


def _walk_to(tl: Timeline, body, gait, scene, rng, level, goal_xy, final_xy, final_yaw, via=None,
             turn_early=0.3, max_length=MAX_ROUTE) -> bool:
    st = tl.state
    route = plan_route(scene, st.pelvis[:2], st.level, goal_xy, level, rng, via=via, exit_xy=st.exit,
                       final_xy=final_xy)
    if route is None or route.length > max_length:
        return False
    speed = 0.5 + 1.3 * float(rng.random()) ** 0.75      # 0.5-1.8 m/s, mean ~1.24
    seg, end = walk_segment(body, gait, scene, st, route, speed, final_yaw, rng, turn_early)
    end.level = level
    end.exit = goal_xy if final_xy is not None else None
    tl.add(seg, end, blend=int(rng.integers(9, 16)))
    return True


def _try_activity(tl: Timeline, kind: str, body, gait, scene, rng) -> bool:
    st = tl.state
    offered = {"sit": scene.seats, "touch": scene.touches, "step": scene.steps}.get(kind)
    levels = list(range(len(scene.levels)))
    if offered is not None:
        levels = sorted({a.level for a in offered})
        if not levels:
            return False
    other = [k for k in levels if k != st.level]
    # About half the time the activity is on another level: the walk takes the stairs.
    # Now and then the activity is on another level: the walk there takes the stairs.
    level = int(rng.choice(other)) if other and (rng.random() < 0.3 or st.level not in levels) else st.level
    blend = lambda: int(rng.integers(9, 16))            # noqa: E731  0.3-0.5 s
    if kind == "idle":
        seg, end = idle(body, gait, st, rng, rng.uniform(1.5, 4.5))
        tl.add(seg, end, blend())
        return True
    if kind == "stairs":
        # Up or down the nearest flight, to a free spot a little past its far end.
        flights = [f for f in scene.flights if st.level in (f.lower, f.upper)]
        if not flights:
            return False
        fl = flights[int(rng.integers(0, len(flights)))]
        up = st.level == fl.lower
        target_level = fl.upper if up else fl.lower
        travel = fl.axis if up else -fl.axis
        far = fl.landing(up)
        for _ in range(6):
            ang = rng.uniform(-1.2, 1.2)
            c, s_ = np.cos(ang), np.sin(ang)
            d = np.array((c * travel[0] - s_ * travel[1], s_ * travel[0] + c * travel[1]))
            goal = far + d * rng.uniform(0.4, 1.8)
            if scene.is_free(target_level, goal):
                return _walk_to(tl, body, gait, scene, rng, target_level, goal, None, None, max_length=12.0)
        return False
    if kind == "wander":
        goal = _random_free(scene, level, rng)
        if goal is None or (level == st.level and not 1.2 < np.linalg.norm(goal - st.pelvis[:2]) < 5.0):
            return False
        via = None
        if rng.random() < 0.3:
            v = _random_free(scene, st.level, rng)
            via = [v] if v is not None else None
        return _walk_to(tl, body, gait, scene, rng, level, goal, None, None, via=via, max_length=12.0)
    if kind == "sit":
        seats = [s for s in scene.seats if s.level == level]
        for i in _nearby_first(rng, st.pelvis[:2], [s.front for s in seats], 4):
            plan = plan_sit(body, gait, scene, seats[i], rng)
            if plan is None:
                continue
            approach = plan.stand_xy + direction(plan.seat.yaw) * 0.7
            if not scene.is_free(level, approach):
                continue
            # Turn while still walking in: the last steps back up to the seat, knees away from it.
            if _walk_to(tl, body, gait, scene, rng, level, approach, plan.stand_xy, plan.seat.yaw,
                        turn_early=0.9):
                seg, end = sit(body, gait, tl.state, plan, rng)
                tl.add(seg, end, blend())
                return True
        return False
    if kind == "touch":
        spots = [t for t in scene.touches if t.level == level]
        for i in _nearby_first(rng, st.pelvis[:2], [t.point for t in spots], 5):
            plan = plan_touch(body, gait, scene, spots[i], rng)
            if plan is None:
                continue
            approach = plan.stand_xy + plan.spot.side * 0.5
            if _walk_to(tl, body, gait, scene, rng, level, approach, plan.stand_xy, plan.yaw):
                seg, end = touch(body, gait, tl.state, plan, rng)
                tl.add(seg, end, blend())
                if rng.random() < 0.3:
                    seg, end = idle(body, gait, tl.state, rng, rng.uniform(0.8, 2.5))
                    tl.add(seg, end, blend())
                return True
        return False
    if kind == "step":
        steps = [s for s in scene.steps if s.level == level]
        for i in _nearby_first(rng, st.pelvis[:2], [s.edge for s in steps], 4):
            plan = plan_step(body, gait, steps[i], rng)
            if plan is None:
                continue
            approach = plan.stand_xy + plan.step.normal * 0.55
            if not scene.is_free(level, approach):
                continue
            if _walk_to(tl, body, gait, scene, rng, level, approach, plan.stand_xy, plan.yaw):
                for seg, end in step_up(body, gait, scene, tl.state, plan, rng):
                    tl.add(seg, end, blend())
                tl.state.exit = approach
                return True
        return False
    raise ValueError(kind)


def act(body: Body, gait: Gait, scene: Scene, rng: np.random.Generator, frames: int) -> Motion:
    """A motion of exactly `frames` frames (30 fps) of one character in the scene.

    The character works through an agenda, a random order of the activity kinds (a kind the
    scene cannot offer right now is retried later), so every kind is equally likely to come up
    early in a sequence; most sequences open already at the first activity's spot."""
    agenda = []

    def next_kind():
        if not agenda:
            # Stairs twice (a flight is over in a couple of seconds); seats and touches are the
            # likeliest to be out of reach, so they come up more often, as do step-ups.
            kinds = ["sit", "touch", "step", "stairs", "stairs", "idle"] + [
                k for k, p in (("sit", 0.6), ("touch", 0.4), ("step", 0.5)) if rng.random() < p]
            agenda.extend(str(k) for k in rng.permutation(kinds))
            if rng.random() < 0.3:
                agenda.insert(int(rng.integers(0, len(agenda) + 1)), "wander")
        return agenda.pop(0)

    start = None
    first = next_kind()
    if first != "idle" and first != "wander":
        start = _start_at_activity(body, gait, scene, rng, first)
        if start is not None and first == "stairs":
            agenda.insert(0, "stairs")             # standing near the flight; now take it
    if start is None:
        agenda.insert(0, first)
        tl = Timeline(body, scene, standing_start(body, gait, scene, rng))
        if rng.random() < 0.4:
            seg, end = idle(body, gait, tl.state, rng, rng.uniform(0.5, 2.0))
            tl.add(seg, end)
    else:
        stance, perform = start
        tl = Timeline(body, scene, stance)
        for seg, end in perform(tl):
            tl.add(seg, end, int(rng.integers(9, 16)))
        tl.state.exit = stance.exit
    failures = 0
    # Act for longer than needed, then keep the stretch richest in activity.
    while tl.n < int(frames * 3.0):
        kind = next_kind()
        if _try_activity(tl, kind, body, gait, scene, rng):
            failures = 0
            continue
        failures += 1
        if failures < 6:
            agenda.append(kind)                    # perhaps possible from somewhere else
        else:
            seg, end = idle(body, gait, tl.state, rng, rng.uniform(1.0, 2.0))
            tl.add(seg, end)
            failures = 0
    motion = tl.finish()
    return crop(motion, _richest_start(motion.tag, frames), frames)


def _richest_start(tag: np.ndarray, frames: int) -> int:
    """Start frame of the `frames`-long stretch with the most non-walking activity; the score is
    concave in each kind's frame count, so a stretch with several kinds beats one long sit."""
    best, best_score = 0, -1.0
    kinds = [TAG[k] for k in TAGS if k != "walk"]
    onehot = np.stack([tag == k for k in kinds], 1).astype(float)
    cum = np.concatenate([np.zeros((1, len(kinds))), np.cumsum(onehot, 0)])
    for s in range(0, len(tag) - frames + 1, 10):
        score = np.sqrt(np.minimum(cum[s + frames] - cum[s], 150)).sum()
        if score > best_score:
            best, best_score = s, score
    return best
