"""The activities a character does in a scene, each from where it stands: sit on a seat, touch or
lean on a wall / table / cabinet, step onto a box (one path serves these three: `_USES`), take the
stairs to another level, idle, or wander to a random spot; and the walk there. `story.act` strings
them together. Each walk has its own speed (0.5-1.8 m/s, scaled down for short legs).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from .behaviours import idle, walk_segment
from .character import Body
from .feet import NEVER, Plant
from .locomotion import Gait, Stance, foot_target
from .paths import plan_route
from .scenes import Scene
from .sitting import plan_sit, sit
from .stepping import plan_step, step_up
from .timeline import TAG, Timeline
from .touching import plan_touch, touch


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
    return stance_at(body, gait, scene, level, xy, float(rng.uniform(-np.pi, np.pi)))


def _nearby_first(rng, here, points, count):
    """Indices of up to `count` candidates, drawn without replacement, nearer ones likelier
    (keeps walks short so a sequence holds several activities)."""
    if len(points) == 0:
        return []
    d = np.linalg.norm(np.asarray(points)[:, :2] - here, axis=1)
    w = np.exp(-d / 1.0) + 1e-9
    return list(rng.choice(len(points), size=min(count, len(points)), replace=False, p=w / w.sum()))


def stance_at(body, gait, scene, level, xy, yaw) -> Stance:
    z = scene.levels[level].z
    lat = np.array((-np.sin(yaw), np.cos(yaw)))
    feet = []
    for side in range(2):
        fy = yaw + gait.toe_out * (1 - 2 * side)
        toe = foot_target(body, side, xy + lat * gait.foot_sep * (1 - 2 * side), fy, z)
        feet.append(Plant(side=side, land=-NEVER, lift=NEVER, toe=toe, yaw=fy, ground=z))
    return Stance(pelvis=np.r_[xy, z + body.pelvis_height], yaw=float(yaw), level=level, feet=feet)


def affordance_places(scene: Scene, kind: str) -> np.ndarray:
    """[n, 2] where the affordances of a kind are (stairs: both landings of every flight)."""
    pts = {"sit": [s.front for s in scene.seats], "touch": [t.point[:2] for t in scene.touches],
           "step": [s.edge for s in scene.steps],
           "stairs": [f.landing(u) for f in scene.flights for u in (False, True)]}.get(kind, [])
    return np.array(pts).reshape(-1, 2)


def _order_near(rng, here: np.ndarray, there: np.ndarray) -> np.ndarray:
    """Indices of `here` [n, 2], those with something of `there` [m, 2] close by first (with
    some randomness); random order when `there` is empty."""
    if len(there) == 0 or len(here) == 0:
        return rng.permutation(len(here))
    d = np.linalg.norm(here[:, None] - there[None], axis=-1).min(1)
    return np.argsort(d + rng.uniform(0, 1.0, len(d)))


@dataclass(frozen=True)
class _Use:
    """How the story uses one kind of affordance (sit, touch, step): the scene's instances and where
    each is, the plan for one, whether the plan's approach point must be checked free (a touch plan
    checks its own way in), how the walk there ends, and doing it once."""
    instances: Callable[[Scene], list]
    place: Callable[[object], np.ndarray]
    plan: Callable                        # (body, gait, scene, instance, rng) -> plan or None
    check_approach: bool
    once: Callable                        # (body, gait, scene, state, plan, rng) -> [(Segment, Stance)]
    tries: int = 4                        # nearest candidates planned before giving up
    turn_early: float = 0.8
    min_route: float = 0.0                # routes this long are taken whatever the reach
    turn_tag: int | None = None


_USES = {
    "sit": _Use(lambda scene: scene.seats, lambda a: a.front,
                lambda body, gait, scene, a, rng: plan_sit(body, gait, scene, a, rng), check_approach=True,
                once=lambda body, gait, scene, state, plan, rng: [sit(body, gait, state, plan, rng)],
                # Turn while still walking in: the last steps back up to the seat, knees away from it.
                turn_early=0.9, min_route=9.0, turn_tag=TAG["sit"]),
    "touch": _Use(lambda scene: scene.touches, lambda a: a.point,
                  lambda body, gait, scene, a, rng: plan_touch(body, gait, scene, a, rng), check_approach=False,
                  once=lambda body, gait, scene, state, plan, rng: [touch(body, gait, state, plan, rng)], tries=5),
    "step": _Use(lambda scene: scene.steps, lambda a: a.edge,
                 lambda body, gait, scene, a, rng: plan_step(body, gait, a, rng), check_approach=True,
                 once=lambda body, gait, scene, state, plan, rng: step_up(body, gait, scene, state, plan, rng)),
}


def start_at_activity(body, gait, scene, rng, kind, next_kind=None):
    """(Stance, perform) standing ready at an affordance of this kind, or None. One near an
    affordance of `next_kind` is preferred, so the walk to the next activity is short."""
    near = affordance_places(scene, next_kind) if next_kind else np.zeros((0, 2))
    if kind == "stairs" and scene.flights:
        return _start_before_flight(body, gait, scene, rng, near)
    use = _USES.get(kind)
    if use is None:
        return None
    instances = use.instances(scene)
    for i in _order_near(rng, affordance_places(scene, kind), near)[:use.tries]:
        plan = use.plan(body, gait, scene, instances[i], rng)
        if plan is None or (use.check_approach and not scene.is_free(plan.level, plan.approach)):
            continue
        st = stance_at(body, gait, scene, plan.level, plan.stand_xy, plan.facing)
        st.exit = plan.approach
        return st, lambda tl, plan=plan, st=st: _perform_at_start(use, kind, body, gait, scene, tl, st, plan, rng)
    return None


def _perform_at_start(use: _Use, kind, body, gait, scene, tl: Timeline, st: Stance, plan, rng) -> list:
    """The activity done once, and more often than not again (a step-up only when it ends where it began)."""
    out = use.once(body, gait, scene, tl.state, plan, rng)
    if kind == "step":
        if not plan.turn and rng.random() < 0.6:
            out += use.once(body, gait, scene, out[-1][1], plan, rng)
    elif rng.random() < 0.6:
        out += use.once(body, gait, scene, replace(tl.state, pelvis=st.pelvis.copy()), plan, rng)
    return out


def _start_before_flight(body, gait, scene, rng, near):
    """A little way before either end of a flight, facing roughly towards it."""
    k = int(_order_near(rng, affordance_places(scene, "stairs"), near)[0])
    fl, up = scene.flights[k // 2], k % 2 == 1       # landing k is where the climb should end
    level = fl.lower if up else fl.upper
    travel = fl.axis if up else -fl.axis
    for _ in range(6):
        xy = fl.landing(not up) - travel * rng.uniform(0.6, 2.0) + np.array(
            (-travel[1], travel[0])) * rng.uniform(-0.8, 0.8)
        if scene.is_free(level, xy):
            yaw = float(np.arctan2(travel[1], travel[0]) + rng.uniform(-1.5, 1.5))
            return stance_at(body, gait, scene, level, xy, yaw), lambda tl: []
    return None


MAX_ROUTE = 4.5      # metres; longer routes are declined for a nearer target when one exists


def _walk_to(tl: Timeline, body, gait, scene, rng, level, goal_xy, final_xy, final_yaw, via=None,
             turn_early=0.8, max_length=MAX_ROUTE, turn_tag: int | None = None) -> bool:
    """Walk to goal (then final) on `level`. `turn_tag`: label the closing turn with this
    behaviour instead (turning to sit is the start of sitting down)."""
    st = tl.state
    route = plan_route(scene, st.pelvis[:2], st.level, goal_xy, level, rng, via=via, exit_xy=st.exit,
                       final_xy=final_xy)
    if route is None or route.length > max_length:
        return False
    speed = 0.5 + 1.3 * float(rng.random()) ** 0.5       # 0.5-1.8 m/s, mean ~1.37 (preferred ~1.3)
    # Dynamic similarity: comparable gaits scale with sqrt(leg length); shorter legs walk slower.
    speed *= float(np.clip(np.sqrt(body.leg_length.mean() / 0.85), 0.85, 1.0))
    seg, end = walk_segment(body, gait, scene, st, route, speed, final_yaw, rng, turn_early)
    if turn_tag is not None:
        seg.tag[seg.final_turn:] = turn_tag
    end.level = level
    end.exit = goal_xy if final_xy is not None else None
    tl.add(seg, end, blend=int(rng.integers(9, 16)))
    return True


def try_activity(tl: Timeline, kind: str, body, gait, scene, rng, reach: float = MAX_ROUTE,
                 repeat: float = 0.15) -> bool:
    """Walk to and do one activity of this kind (again, with probability `repeat`); False when
    none is reachable within `reach` metres of route (nothing is added then)."""
    st = tl.state
    offered = {"sit": scene.seats, "touch": scene.touches, "step": scene.steps}.get(kind)
    levels = list(range(len(scene.levels)))
    if offered is not None:
        levels = sorted({a.level for a in offered})
        if not levels:
            return False
    other = [k for k in levels if k != st.level]
    # Now and then the activity is on another level: the walk there takes the stairs.
    level = int(rng.choice(other)) if other and (rng.random() < 0.3 or st.level not in levels) else st.level

    def blend():
        return int(rng.integers(9, 16))                 # 0.3-0.5 s

    if kind == "idle":
        seg, end = idle(body, gait, st, rng, rng.uniform(1.2, 3.0), scene)
        tl.add(seg, end, blend())
        return True
    if kind == "stairs":
        return _take_stairs(tl, body, gait, scene, rng, reach, repeat, blend)
    if kind == "wander":
        return _wander(tl, body, gait, scene, rng, level, reach)
    if kind in _USES:
        return _use_affordance(tl, kind, body, gait, scene, rng, level, reach, repeat, blend)
    raise ValueError(kind)


def _use_affordance(tl: Timeline, kind, body, gait, scene, rng, level, reach, repeat, blend) -> bool:
    """Sit, touch or step up: plan the nearest instances on `level` in turn, walk to the first that
    can be done and do it (a step-up again only when it ends where it began)."""
    use = _USES[kind]
    instances = [a for a in use.instances(scene) if a.level == level]
    for i in _nearby_first(rng, tl.state.pelvis[:2], [use.place(a) for a in instances], use.tries):
        plan = use.plan(body, gait, scene, instances[i], rng)
        if plan is None:
            continue
        approach = plan.approach
        if use.check_approach and not scene.is_free(level, approach):
            continue
        if not _walk_to(tl, body, gait, scene, rng, level, approach, plan.stand_xy, plan.facing,
                        turn_early=use.turn_early, max_length=max(reach, use.min_route), turn_tag=use.turn_tag):
            continue
        if kind == "step":
            _add(tl, use.once(body, gait, scene, tl.state, plan, rng), blend)
            if not plan.turn and rng.random() < repeat:       # back where it started: again
                _add(tl, use.once(body, gait, scene, tl.state, plan, rng), blend)
            tl.state.exit = approach
        else:
            for _ in range(1 + (rng.random() < repeat)):      # sometimes again
                _add(tl, use.once(body, gait, scene, tl.state, plan, rng), blend)
        return True
    return False


def _add(tl: Timeline, parts, blend) -> None:
    for seg, end in parts:
        tl.add(seg, end, blend())


def _take_stairs(tl: Timeline, body, gait, scene, rng, reach, repeat, blend) -> bool:
    """Up or down a flight to a free spot a little past its far end; sometimes back again."""
    flights = [f for f in scene.flights if tl.state.level in (f.lower, f.upper)]
    if not flights:
        return False
    fl = flights[int(rng.integers(0, len(flights)))]
    for leg in range(2):
        up = tl.state.level == fl.lower
        target_level = fl.upper if up else fl.lower
        travel = fl.axis if up else -fl.axis
        far = fl.landing(up)
        cells = (np.argwhere(scene.levels[target_level].free) + 0.5) * 0.05
        rel = cells - far
        dist = np.linalg.norm(rel, axis=1)
        ok = (dist > 0.4) & (dist < 2.2) & (rel @ travel > 0.2 * dist)
        if not ok.any():
            return leg > 0
        goal = cells[rng.choice(np.nonzero(ok)[0])]
        if not _walk_to(tl, body, gait, scene, rng, target_level, goal, None, None,
                        max_length=max(reach, 12.0)):
            return leg > 0
        if leg == 1 or rng.random() > max(repeat, 0.4):
            return True
        seg, end = idle(body, gait, tl.state, rng, rng.uniform(0.3, 1.0), scene)
        tl.add(seg, end, blend())
    return True


def _wander(tl: Timeline, body, gait, scene, rng, level, reach) -> bool:
    """A walk to a random free spot (1.2-5 m away on this level), now and then by way of another."""
    st = tl.state
    goal = _random_free(scene, level, rng)
    if goal is None or (level == st.level and not 1.2 < np.linalg.norm(goal - st.pelvis[:2]) < 5.0):
        return False
    via = None
    if rng.random() < 0.3:
        v = _random_free(scene, st.level, rng)
        via = [v] if v is not None else None
    return _walk_to(tl, body, gait, scene, rng, level, goal, None, None, via=via, max_length=max(reach, 12.0))
