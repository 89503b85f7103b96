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
from .timeline import Motion, Timeline

ACTIVITIES = ("sit", "touch", "step", "idle", "wander")
_WEIGHTS = np.array([1.0, 1.0, 1.0, 0.45, 0.35])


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


def _walk_to(tl: Timeline, body, gait, scene, rng, level, goal_xy, final_xy, final_yaw, via=None) -> bool:
    st = tl.state
    route = plan_route(scene, st.pelvis[:2], st.level, goal_xy, level, rng, via=via, exit_xy=st.exit,
                       final_xy=final_xy)
    if route is None:
        return False
    speed = float(rng.uniform(0.5, 1.8))
    seg, end = walk_segment(body, gait, scene, st, route, speed, final_yaw, rng)
    end.level = level
    end.exit = goal_xy if final_xy is not None else None
    tl.add(seg, end, blend=int(rng.integers(9, 16)))
    return True


def _try_activity(tl: Timeline, kind: str, body, gait, scene, rng) -> bool:
    st = tl.state
    levels = list(range(len(scene.levels)))
    other = [k for k in levels if k != st.level]
    level = int(rng.choice(other)) if other and rng.random() < 0.55 else st.level
    blend = lambda: int(rng.integers(9, 16))            # noqa: E731  0.3-0.5 s
    if kind == "idle":
        seg, end = idle(body, gait, st, rng, rng.uniform(1.0, 3.5))
        tl.add(seg, end, blend())
        return True
    if kind == "wander":
        goal = _random_free(scene, level, rng)
        if goal is None or np.linalg.norm(goal - st.pelvis[:2]) < 1.0:
            return False
        via = None
        if rng.random() < 0.3:
            v = _random_free(scene, st.level, rng)
            via = [v] if v is not None else None
        return _walk_to(tl, body, gait, scene, rng, level, goal, None, None, via=via)
    if kind == "sit":
        seats = [s for s in scene.seats if s.level == level]
        for i in rng.permutation(len(seats))[:4]:
            plan = plan_sit(body, gait, scene, seats[i], rng)
            if plan is None:
                continue
            approach = plan.stand_xy + direction(plan.seat.yaw) * 0.55
            if not scene.is_free(level, approach):
                continue
            if _walk_to(tl, body, gait, scene, rng, level, approach, plan.stand_xy, plan.seat.yaw):
                seg, end = sit(body, gait, tl.state, plan, rng)
                tl.add(seg, end, blend())
                return True
        return False
    if kind == "touch":
        spots = [t for t in scene.touches if t.level == level]
        for i in rng.permutation(len(spots))[:5]:
            plan = plan_touch(body, gait, scene, spots[i], rng)
            if plan is None:
                continue
            approach = plan.stand_xy + plan.spot.side * 0.5
            if _walk_to(tl, body, gait, scene, rng, level, approach, plan.stand_xy, plan.yaw):
                seg, end = touch(body, gait, tl.state, plan, rng)
                tl.add(seg, end, blend())
                return True
        return False
    if kind == "step":
        steps = [s for s in scene.steps if s.level == level]
        for i in rng.permutation(len(steps))[:4]:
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
    """A motion of exactly `frames` frames (30 fps) of one character in the scene."""
    tl = Timeline(body, scene, standing_start(body, gait, scene, rng))
    if rng.random() < 0.4:
        seg, end = idle(body, gait, tl.state, rng, rng.uniform(0.5, 2.0))
        tl.add(seg, end)
    last = None
    while tl.n < frames:
        w = _WEIGHTS.copy()
        if last is not None:
            w[ACTIVITIES.index(last)] *= 0.3            # vary what comes next
        kind = str(rng.choice(ACTIVITIES, p=w / w.sum()))
        for _ in range(3):
            if _try_activity(tl, kind, body, gait, scene, rng):
                break
            kind = str(rng.choice(ACTIVITIES, p=w / w.sum()))
        else:
            seg, end = idle(body, gait, tl.state, rng, rng.uniform(1.0, 2.0))
            tl.add(seg, end)
        last = kind
    return tl.finish(frames)
