"""Sitting down on a seat, staying a while, standing up again; feet planted throughout."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .behaviours import look_around, ramp, standing_channels
from .character import Body
from .feet import minimum_jerk
from .locomotion import Gait, Segment, Stance, foot_extent
from .paths import FPS
from .scenes import Scene, Seat, heading
from .timeline import TAG


@dataclass
class SitPlan:
    seat: Seat
    stand_xy: np.ndarray        # pelvis xy standing in front of the seat (feet below it)
    seated: np.ndarray          # [3] pelvis seated
    recline: float              # seated spine pitch

    @property
    def level(self) -> int:
        return self.seat.level

    @property
    def facing(self) -> float:
        """Yaw while seated, and at the end of the walk in."""
        return self.seat.yaw

    @property
    def approach(self) -> np.ndarray:
        """[2] where the walk in arrives from (and where the character leaves by): 0.7 m ahead."""
        return self.stand_xy + heading(self.seat.yaw) * 0.7


def plan_sit(body: Body, gait: Gait, scene: Scene, seat: Seat, rng) -> SitPlan | None:
    f = heading(seat.yaw)
    k = body.height / 1.7
    floor = scene.levels[seat.level].z
    hip_z = seat.height + 0.085 * k
    v = hip_z - (floor + body.ankle_height)
    reach = 0.93 * body.leg_length.min()
    back, front = foot_extent(body, 0)
    # Feet this far in front of the seat's edge: heels clear of it, and room for the knees while
    # turning and backing up to it.
    clear = max(back + 0.06, 0.22)
    # Short legs on a high seat perch on its front edge: sit no deeper than the planted feet reach from.
    deepest = np.sqrt(max(reach ** 2 - v ** 2, 0.0)) - clear
    if deepest < 0.08:
        return None                                       # too high a seat for these legs
    d_in = float(np.clip(rng.uniform(0.12, 0.24), 0.08, min(seat.depth - 0.18, deepest)))
    least = d_in + clear
    d_ha = max(body.thigh.min() * rng.uniform(0.7, 1.0), least)
    if d_ha ** 2 + v ** 2 > reach ** 2:
        d_ha = np.sqrt(reach ** 2 - v ** 2)
    stand_xy = seat.front + f * (d_ha - d_in)
    seated = np.r_[seat.front - f * d_in, hip_z + body.hip_below_pelvis]
    if seat.backrest:
        gap = seat.depth - d_in
        recline = -min(0.12, max(np.arcsin(np.clip((gap - 0.08) / (0.55 * k), 0, 1)), 0.0))
        recline = float(rng.uniform(recline, 0.15))
    else:
        recline = float(rng.uniform(0.0, 0.25))
    return SitPlan(seat=seat, stand_xy=stand_xy, seated=seated, recline=recline)


def sit(body: Body, gait: Gait, state: Stance, plan: SitPlan, rng):
    """Lower onto the seat, stay, stand up again; feet planted throughout."""
    k = body.height / 1.7
    t_down, t_hold, t_up = (int(rng.uniform(*r) * FPS) for r in ((0.9, 1.6), (2.5, 7.0), (0.9, 1.5)))
    n = t_down + t_hold + t_up
    ch, amps = standing_channels(gait, n)
    p0, p1 = state.pelvis.copy(), plan.seated
    pelvis = np.zeros((n, 3))
    lean = np.zeros(n)
    tilt = np.zeros(n)
    seated_tilt = rng.uniform(-0.25, -0.05)
    peak_down, peak_up = rng.uniform(0.45, 0.8), rng.uniform(0.55, 0.9)
    u = np.arange(t_down) / max(t_down - 1, 1)
    pelvis[:t_down, :2] = p0[:2] + (p1[:2] - p0[:2]) * minimum_jerk(np.clip(u * 1.15, 0, 1))[:, None]
    pelvis[:t_down, 2] = p0[2] + (p1[2] - p0[2]) * minimum_jerk(u ** 1.1)
    lean[:t_down] = gait.lean + (plan.recline - gait.lean) * minimum_jerk(u) + peak_down * np.sin(np.pi * u) ** 1.5
    # The pelvis rolls back only once the weight is on the seat; before that the trunk leans
    # forward over the feet.
    tilt[:t_down] = gait.pelvis_tilt + (seated_tilt - gait.pelvis_tilt) * minimum_jerk((u - 0.5) / 0.5)
    th = np.arange(t_hold) / FPS
    pelvis[t_down:t_down + t_hold] = p1
    pelvis[t_down:t_down + t_hold, 2] += 0.003 * np.sin(2 * np.pi * 0.25 * th)
    lean[t_down:t_down + t_hold] = plan.recline + 0.02 * np.sin(2 * np.pi * rng.uniform(0.1, 0.3) * th)
    tilt[t_down:t_down + t_hold] = seated_tilt
    u = np.arange(t_up) / max(t_up - 1, 1)
    sl = slice(t_down + t_hold, n)
    pelvis[sl, :2] = p1[:2] + (p0[:2] - p1[:2]) * minimum_jerk(u ** 0.8)[:, None]
    pelvis[sl, 2] = p1[2] + (p0[2] - p1[2]) * minimum_jerk(np.clip((u - 0.15) / 0.85, 0, 1))
    lean[sl] = plan.recline + (gait.lean - plan.recline) * minimum_jerk(u) + peak_up * np.sin(np.pi * u ** 0.8) ** 1.5
    tilt[sl] = seated_tilt + (gait.pelvis_tilt - seated_tilt) * minimum_jerk(u / 0.5)
    ch["spine_pitch"], ch["pitch"] = lean, tilt
    ch["head_pitch"] = gait.head_pitch - 0.5 * (lean - gait.lean)
    hy, hp = look_around(rng, t_hold, amount=0.6)
    fade = ramp(t_hold, 0, t_hold, 10, 10)
    ch["head_yaw"][t_down:t_down + t_hold] = hy * fade
    ch["head_pitch"][t_down:t_down + t_hold] += hp * fade
    # Hands: on the thighs while seated, pushing on them to stand up (or resting at the sides).
    w = ramp(n, int(0.45 * t_down), t_down + t_hold + int(0.85 * t_up), int(0.5 * t_down), int(0.35 * t_up))
    ch["weight:thigh"][:] = w[:, None]
    ch["target:thigh"][:] = (rng.uniform(0.55, 0.85), rng.uniform(0.06, 0.1) * k, rng.uniform(0.0, 0.04))
    ch["elbow_flex"][:] = gait.elbow
    seat = np.zeros(n, bool)
    seat[t_down - 1:t_down + t_hold + 1] = True
    segment = Segment(n=n, pelvis=pelvis, yaw=np.full(n, state.yaw), channels=ch, amps=amps,
                      tag=np.full(n, TAG["sit"]), lifts={}, plants=[], seat=seat,
                      seat_point=np.r_[plan.seated[:2], plan.seat.height])
    return segment, replace(state, pelvis=pelvis[-1].copy())
