"""Stepping up onto a box: one foot then the other, a moment on top, and down again (backwards, or
after turning round on top, forwards)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .behaviours import idle, standing_channels, walk_segment
from .character import Body
from .feet import NEVER, Plant, minimum_jerk
from .locomotion import Gait, Segment, Stance, ankle_xy_of, foot_extent, foot_target, wrap
from .paths import Route
from .scenes import Scene, StepUp
from .timeline import TAG


@dataclass
class StepPlan:
    step: StepUp
    stand_xy: np.ndarray
    yaw: float
    top_ankles: np.ndarray      # [2, 2]
    turn: bool                  # turn round on top and step down forwards

    @property
    def level(self) -> int:
        return self.step.level

    @property
    def facing(self) -> float:
        return self.yaw

    @property
    def approach(self) -> np.ndarray:
        """[2] where the walk in arrives from: 0.55 m out from the standing spot."""
        return self.stand_xy + self.step.normal * 0.55


def plan_step(body: Body, gait: Gait, step: StepUp, rng) -> StepPlan | None:
    n = step.normal
    back, front = foot_extent(body, 0)
    if step.depth < back + front + 0.1:
        return None
    stand_xy = step.edge + n * (front + rng.uniform(0.06, 0.14))
    yaw = float(np.arctan2(-n[1], -n[0]))
    lat = np.array((-np.sin(yaw), np.cos(yaw)))
    turn = step.depth >= 0.8 and step.width >= 0.8 and rng.random() < 0.5
    mid = 0.5 * step.depth if turn else float(np.clip(0.5 * step.depth, back + 0.06, 0.4))
    ankle_in = mid - 0.5 * (front - back)
    ankle_in = float(np.clip(ankle_in, back + 0.04, step.depth - front - 0.04))
    top = np.array([step.edge - n * ankle_in + lat * gait.foot_sep * (1 - 2 * s) for s in range(2)])
    return StepPlan(step=step, stand_xy=stand_xy, yaw=yaw, top_ankles=top, turn=turn)


def step_up(body: Body, gait: Gait, scene: Scene, state: Stance, plan: StepPlan, rng):
    """Step onto the box, stand a moment, step down (backwards, or turn round and step forwards).
    Returns a list of (Segment, Stance) to append in order."""
    up = _step_onto(body, gait, state, plan, rng)
    hold, cur = idle(body, gait, up[1], rng, rng.uniform(1.5, 4.0), scene)
    hold.tag[:] = TAG["step_up"]
    out = [up, (hold, cur)]
    down_yaw = plan.yaw
    if plan.turn:
        turned = _turn_round_on_top(body, gait, scene, cur, plan, rng)
        if turned is not None:
            out.append(turned)
            cur = turned[1]
            down_yaw = plan.yaw + np.pi
    out.append(_step_down(body, gait, scene, cur, plan, down_yaw, state.level, rng))
    return out


def _two_steps(body: Body, feet: list[Plant], first: int, times, ankles, yaws, ground: float,
               toe_off: float, clearance: float):
    """Plants of two steps, foot `first` and then the other, each (lift, land) frames from `times`,
    to ankles [2, 2] facing yaws [2] on a surface at height `ground`. Returns (plants, lifts, feet)."""
    feet = list(feet)
    plants, lifts = [], {}
    for side, (lift, land) in zip((first, 1 - first), times):
        toe = foot_target(body, side, ankles[side], yaws[side], ground)
        yaw = float(feet[side].yaw + wrap(yaws[side] - feet[side].yaw))
        p = Plant(side=side, land=land, lift=NEVER, toe=toe, yaw=yaw, ground=ground, heel_strike=0.0,
                  toe_off=toe_off, clearance=clearance)
        lifts[side] = lift
        plants.append(p)
        feet[side] = p
    return plants, lifts, feet


def _step_onto(body: Body, gait: Gait, state: Stance, plan: StepPlan, rng) -> tuple[Segment, Stance]:
    """Up: lead foot, then the other beside it; the pelvis rises as the weight transfers."""
    st = plan.step
    lead = int(rng.integers(0, 2))
    t1 = int(rng.uniform(4, 9))
    s1 = int(rng.uniform(14, 20))
    t2 = t1 + s1 + int(rng.uniform(6, 12))
    s2 = int(rng.uniform(13, 18))
    n_up = t2 + s2 + int(rng.uniform(6, 12))
    yaws = [plan.yaw + gait.toe_out * 0.5 * (1 - 2 * side) for side in range(2)]
    plants, lifts, feet = _two_steps(body, state.feet, lead, ((t1, t1 + s1), (t2, t2 + s2)), plan.top_ankles,
                                     yaws, st.top, toe_off=gait.toe_off * 0.5, clearance=0.05 + gait.clearance)
    top_xy = plan.top_ankles.mean(0)
    z_top = st.top + body.pelvis_height
    t = np.arange(n_up, dtype=float)
    u = np.clip((t - (t1 + 0.3 * s1)) / (t2 + s2 + 4 - (t1 + 0.3 * s1)), 0, 1)
    pelvis = np.zeros((n_up, 3))
    pelvis[:, :2] = state.pelvis[:2] + (top_xy - state.pelvis[:2]) * minimum_jerk(u)[:, None]
    pelvis[:, 2] = state.pelvis[2] + (z_top - state.pelvis[2]) * minimum_jerk(u ** 1.2)
    ch, amps = standing_channels(gait, n_up)
    ch["spine_pitch"] = gait.lean + rng.uniform(0.1, 0.3) * np.sin(np.pi * u)
    ch["head_pitch"] = gait.head_pitch + 0.25 * np.sin(np.pi * np.clip(t / (t2 + s2), 0, 1))
    ch["arm_flex"] = ch["arm_flex"] + 0.15 * np.sin(np.pi * u)[:, None] * np.array(
        (1.0, -1.0) if lead == 1 else (-1.0, 1.0))
    seg = Segment(n=n_up, pelvis=pelvis, yaw=np.full(n_up, state.yaw), channels=ch, amps=amps,
                  tag=np.full(n_up, TAG["step_up"]), lifts=lifts, plants=plants)
    return seg, Stance(pelvis=pelvis[-1].copy(), yaw=state.yaw, level=state.level, feet=feet, exit=state.exit)


def _turn_round_on_top(body: Body, gait: Gait, scene: Scene, cur: Stance, plan: StepPlan,
                       rng) -> tuple[Segment, Stance] | None:
    """Turn on the spot to face the near edge; None when a foot of the turn would leave the top."""
    top = plan.step.top
    route = Route(xy=np.repeat(cur.pelvis[None, :2], 2, 0), heading=np.zeros(2), curvature=np.zeros(2))
    turned, after = walk_segment(body, gait, scene, cur, route, 0.5, plan.yaw + np.pi, rng)
    on_top = all(abs(float(scene.surface_height(ankle_xy_of(body, p), top + 0.02)) - top) < 1e-6
                 and abs(float(scene.surface_height(p.toe[:2], top + 0.02)) - top) < 1e-6
                 for p in turned.plants)
    if not on_top:
        return None
    turned.tag[:] = TAG["step_up"]
    return turned, after


def _step_down(body: Body, gait: Gait, scene: Scene, cur: Stance, plan: StepPlan, down_yaw: float,
               level: int, rng) -> tuple[Segment, Stance]:
    """Down: backwards onto where the feet were, or forwards off the near edge after the turn."""
    st = plan.step
    forward = down_yaw != plan.yaw
    n_dir = st.normal
    back, front = foot_extent(body, 0)
    floor = float(scene.surface_height(plan.stand_xy, st.top - 0.1))
    lat = np.array((-np.sin(down_yaw), np.cos(down_yaw)))
    base = st.edge + n_dir * (back + rng.uniform(0.1, 0.18)) if forward else plan.stand_xy
    t1 = int(rng.uniform(3, 8))
    s1 = int(rng.uniform(13, 19))
    t2 = t1 + s1 + int(rng.uniform(5, 10))
    s2 = int(rng.uniform(12, 17))
    n_dn = t2 + s2 + int(rng.uniform(8, 14))
    first = int(rng.integers(0, 2))
    ankles = [base + lat * gait.foot_sep * (1 - 2 * side) for side in range(2)]
    yaws = [down_yaw + gait.toe_out * (1 - 2 * side) for side in range(2)]
    plants, lifts, feet = _two_steps(body, cur.feet, first, ((t1, t1 + s1), (t2, t2 + s2)), ankles, yaws, floor,
                                     toe_off=0.0, clearance=0.04 + gait.clearance)
    t = np.arange(n_dn, dtype=float)
    u = np.clip((t - t1) / (t2 + s2 - t1), 0, 1)
    pelvis = np.zeros((n_dn, 3))
    pelvis[:, :2] = cur.pelvis[:2] + (base - cur.pelvis[:2]) * minimum_jerk(u)[:, None]
    pelvis[:, 2] = cur.pelvis[2] + (floor + body.pelvis_height - cur.pelvis[2]) * minimum_jerk(u ** 0.8)
    ch, amps = standing_channels(gait, n_dn)
    ch["spine_pitch"] = gait.lean + rng.uniform(0.05, 0.2) * np.sin(np.pi * u)
    ch["head_pitch"] = gait.head_pitch + 0.3 * np.sin(np.pi * u)
    seg = Segment(n=n_dn, pelvis=pelvis, yaw=np.full(n_dn, cur.yaw), channels=ch, amps=amps,
                  tag=np.full(n_dn, TAG["step_up"]), lifts=lifts, plants=plants)
    exit_xy = st.edge + n_dir * 0.8
    return seg, Stance(pelvis=pelvis[-1].copy(), yaw=cur.yaw, level=level, feet=feet, exit=exit_xy)
