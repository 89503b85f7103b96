"""Touching: standing at a wall, table or backrest, reaching a hand (or both) to it, leaning a little, letting go."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .behaviours import ramp, standing_channels
from .character import Body
from .feet import smoothstep
from .kinematics import Controls, solve_pose
from .locomotion import Gait, Segment, Stance, foot_target
from .paths import FPS
from .scenes import CLUTTER, FURNITURE, WALL, Scene, TouchSpot, points_in_boxes
from .timeline import TAG


@dataclass
class TouchPlan:
    spot: TouchSpot
    stand_xy: np.ndarray
    yaw: float
    hands: tuple                # sides used
    wrists: np.ndarray          # [2, 3] wrist targets
    surface: np.ndarray         # [2, 3] the touched surface points
    lean: float

    @property
    def level(self) -> int:
        return self.spot.level

    @property
    def facing(self) -> float:
        return self.yaw

    @property
    def approach(self) -> np.ndarray:
        """[2] where the walk in arrives from: 0.5 m back from the standing spot."""
        return self.stand_xy + self.spot.side * 0.5


def plan_touch(body: Body, gait: Gait, scene: Scene, spot: TouchSpot, rng) -> TouchPlan | None:
    """Where to stand and how far to lean so a hand (or both) rests on the spot."""
    k = body.height / 1.7
    n3 = spot.normal
    side = spot.side
    yaw = float(np.arctan2(-side[1], -side[0]))
    lat = np.array((-np.sin(yaw), np.cos(yaw)))
    both = rng.random() < (0.4 if not spot.vertical else 0.25)
    hands = (0, 1) if both else (int(rng.integers(0, 2)),)
    off = 0.035 * k
    surface = np.repeat(spot.point[None], 2, 0)
    if both:
        spread = rng.uniform(0.15, 0.25) * k
        surface[0, :2] += lat * spread
        surface[1, :2] -= lat * spread
    wrists = surface + n3 * off
    floor = scene.levels[spot.level].z
    # Candidate standing distances and leans, solved in one batch; pick the most comfortable reach.
    dists = np.linspace(0.3, 0.85, 12) if spot.vertical else np.linspace(0.12, 0.5, 9)
    leans = np.array([0.0, 0.1, 0.2]) if spot.vertical else np.linspace(0.0, 0.7, 8)
    dd, ll = np.meshgrid(dists, leans, indexing="ij")
    dd, ll = dd.ravel(), ll.ravel()
    m = len(dd)
    c = Controls.zeros(m)
    shoulder_lat = np.zeros(2)
    if not both:
        shoulder_lat = lat * (0.18 * k * (1 if hands[0] == 0 else -1))
    base = spot.point[:2] + side * spot.inset - shoulder_lat
    c.pelvis[:, :2] = base + side[None] * dd[:, None]
    c.pelvis[:, 2] = floor + body.pelvis_height
    c.yaw[:] = yaw
    c.pitch[:] = gait.pelvis_tilt
    c.spine_pitch[:] = gait.lean + ll
    c.foot_yaw[:] = yaw
    for s in range(2):
        ankle = c.pelvis[:, :2] + lat * gait.foot_sep * (1 - 2 * s)
        c.toe[:, s] = np.array([foot_target(body, s, a, yaw, floor) for a in ankle])
    x = solve_pose(body, c)
    sh = x[:, [16, 17]]
    ratio = np.linalg.norm(sh - wrists[None], axis=-1) / body.arm_length[None]
    ok = np.all(ratio[:, hands] <= 0.93, 1) & np.all(ratio[:, hands] >= 0.55, 1)
    # Nothing of the body inside the furniture or wall (the hands are checked on the way in), and
    # room for the knees and feet of the last steps in (a knee swings ~25 cm ahead).
    ok &= ~points_in_boxes(x[:, [0, 3, 6, 9, 12, 15, 16, 17, 1, 2]], scene.boxes, -0.04).any(1)
    grown = scene.boxes + np.array([-0.28, -0.28, -0.02, 0.28, 0.28, 0.02])
    ok &= ~points_in_boxes(x[:, [4, 5, 7, 8, 10, 11]], grown[np.isin(scene.kind, (WALL, FURNITURE, CLUTTER))]).any(1)
    if not ok.any():
        return None
    want = rng.uniform(0.72, 0.9)
    score = np.abs(ratio[:, hands].max(1) - want) + 0.3 * ll + 10 * ~ok
    i = int(np.argmin(score))
    stand = c.pelvis[i, :2] + shoulder_lat * 0.0
    # The way in from the free approach point must be clear of solids at body height.
    approach = stand + side * 0.5
    if not scene.is_free(spot.level, approach):
        return None
    hts = floor + np.array([0.15, 0.5, 0.9, 1.3, 1.6])
    line = stand + side[None] * np.linspace(0, 0.5, 6)[:, None]
    pts = np.concatenate([np.c_[np.repeat(line + dl * lat, len(hts), 0), np.tile(hts, len(line))]
                          for dl in (-0.22, 0.0, 0.22)])
    if points_in_boxes(pts, scene.boxes).any():
        return None
    return TouchPlan(spot=spot, stand_xy=stand, yaw=yaw, hands=hands, wrists=wrists, surface=surface,
                     lean=float(ll[i]))


def touch(body: Body, gait: Gait, state: Stance, plan: TouchPlan, rng):
    """Reach to the spot, rest the hand (leaning on it a little), let go."""
    t_reach, t_hold, t_rel = (int(rng.uniform(*r) * FPS) for r in ((0.5, 0.9), (2.0, 5.5), (0.45, 0.8)))
    n = t_reach + t_hold + t_rel
    ch, amps = standing_channels(gait, n)
    t = np.arange(n, dtype=float)
    lean_w = smoothstep(t / (0.8 * t_reach)) * (1 - smoothstep((t - (n - t_rel)) / t_rel))
    ch["spine_pitch"] = gait.lean + plan.lean * lean_w
    ch["head_pitch"] = gait.head_pitch + (0.25 if not plan.spot.vertical else 0.0) * lean_w
    push = rng.uniform(0.0, 0.05) * smoothstep((t - t_reach) / 10.0) * (1 - smoothstep((t - (n - t_rel)) / 10.0))
    pelvis = np.repeat(state.pelvis[None], n, 0)
    pelvis[:, :2] -= plan.spot.side[None] * push[:, None] * 0.5
    pelvis[:, 2] -= 0.01 * lean_w
    w = ramp(n, 0, n, int(0.7 * t_reach), int(0.8 * t_rel))
    # Approach along the surface normal: come in from 10 cm off the surface.
    app = 1 - smoothstep((t - 0.55 * t_reach) / (0.45 * t_reach)) * (
        1 - smoothstep((t - (n - t_rel)) / (0.45 * t_rel)))
    hands = np.zeros((n, 2), bool)
    for s in plan.hands:
        ch["weight:world"][:, s] = w
        ch["target:world"][:, s] = plan.wrists[s][None] + plan.spot.normal[None] * (0.1 * app[:, None])
        hands[t_reach:t_reach + t_hold, s] = True
    ch["elbow_flex"][:] = gait.elbow
    seg = Segment(n=n, pelvis=pelvis, yaw=np.full(n, state.yaw), channels=ch, amps=amps,
                  tag=np.full(n, TAG["touch"]), lifts={}, plants=[], hands=hands, hand_points=plan.surface)
    return seg, replace(state, pelvis=pelvis[-1].copy())
