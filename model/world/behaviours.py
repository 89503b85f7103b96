"""Behaviours other than walking: idle, sit down / stand up, touch or lean, step onto a box.

Each starts from a `Stance` (standing, feet planted), returns a `Segment` of per-frame tracks and
the `Stance` it ends in. Feet stay planted unless the behaviour places new steps (step-up).
Hands go to their targets by arm IK; the pose solver keeps every bone rigid.

Times are frames at 30 fps; world frame Z up, metres; angles radians.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .character import Body
from .feet import NEVER, Plant, minimum_jerk, smoothstep
from .kinematics import ARM_MODES, Controls, solve_pose
from .locomotion import Gait, Segment, Stance, ankle_xy_of, foot_extent, foot_target, walk, wrap
from .paths import FPS, Route
from .scenes import CLUTTER, FURNITURE, WALL, Scene, Seat, StepUp, TouchSpot, points_in_boxes
from .timeline import TAG


def direction(yaw) -> np.ndarray:
    return np.array((np.cos(yaw), np.sin(yaw)))


def standing_channels(gait: Gait, n: int) -> tuple[dict, dict]:
    """Upper-body channels and zero gait amplitudes for n frames of quiet standing."""
    ch = {"pitch": np.full(n, gait.pelvis_tilt), "roll": np.zeros(n),
          "spine_pitch": np.full(n, gait.lean), "spine_roll": np.zeros(n), "spine_twist": np.zeros(n),
          "head_yaw": np.zeros(n), "head_pitch": np.full(n, gait.head_pitch),
          "arm_flex": np.full((n, 2), gait.arm_base), "arm_abduct": np.full((n, 2), gait.arm_abduct),
          "elbow_flex": np.full((n, 2), gait.elbow)}
    for m in ARM_MODES:
        ch["target:" + m] = np.zeros((n, 2, 3))
        ch["weight:" + m] = np.zeros((n, 2))
    amps = {k: np.zeros(n) for k in ("swing", "rot", "sway", "bob", "roll")}
    return ch, amps


def _walk_channels(seg: Segment):
    """Give a walking segment the hand channels (unused while walking)."""
    for m in ARM_MODES:
        seg.channels.setdefault("target:" + m, np.zeros((seg.n, 2, 3)))
        seg.channels.setdefault("weight:" + m, np.zeros((seg.n, 2)))
    return seg


def walk_segment(body, gait, scene, state, route, speed, final_yaw, rng, turn_early=0.8):
    seg, end = walk(body, gait, scene, state, route, speed, final_yaw, rng, TAG["walk"], TAG["stairs"],
                    turn_early=turn_early)
    return _walk_channels(seg), end


def _look_around(rng, n, amount=0.7, hold=(0.8, 2.0)):
    """Head yaw/pitch wandering between random targets (minimum-jerk moves)."""
    yaw, pitch = np.zeros(n), np.zeros(n)
    t, y0, p0 = 0, 0.0, 0.0
    while t < n:
        d = int(rng.uniform(*hold) * FPS)
        y1, p1 = rng.uniform(-amount, amount), rng.uniform(-0.15, 0.2)
        mv = min(int(rng.uniform(0.3, 0.6) * FPS), d)
        u = minimum_jerk(np.arange(d) / max(mv, 1))
        seg = slice(t, min(t + d, n))
        k = seg.stop - seg.start
        yaw[seg] = (y0 + (y1 - y0) * u)[:k]
        pitch[seg] = (p0 + (p1 - p0) * u)[:k]
        t, y0, p0 = t + d, y1, p1
    return yaw, pitch


def _ramp(n, t_in, t_out, d_in=15, d_out=15):
    """Weight 0 -> 1 over [t_in, t_in + d_in], back to 0 over [t_out - d_out, t_out]."""
    t = np.arange(n, dtype=float)
    return smoothstep((t - t_in) / max(d_in, 1)) * (1 - smoothstep((t - (t_out - d_out)) / max(d_out, 1)))


# ---------------------------------------------------------------------------------------------- idle


def idle(body: Body, gait: Gait, state: Stance, rng: np.random.Generator, seconds: float,
         scene: Scene | None = None):
    """Standing: weight shifts, sway, breathing, looking around, a resting arm pose (one whose
    elbows and hands stay clear of the scene's solids, when a scene is given)."""
    n = max(int(seconds * FPS), 10)
    ch, amps = standing_channels(gait, n)
    t = np.arange(n) / FPS
    k = body.height / 1.7
    lat = np.array((-np.sin(state.yaw), np.cos(state.yaw)))
    # Weight shifts towards one foot and back, plus a slow sway.
    shift = np.zeros(n)
    tt, cur = 0, 0.0
    while tt < n:
        d = int(rng.uniform(0.8, 2.5) * FPS)
        nxt = rng.uniform(-0.6, 0.6) * gait.foot_sep
        u = minimum_jerk(np.arange(d) / max(int(0.6 * FPS), 1))
        seg = slice(tt, min(tt + d, n))
        shift[seg] = (cur + (nxt - cur) * u)[:seg.stop - seg.start]
        tt, cur = tt + d, nxt
    shift *= smoothstep(t / 0.5) * smoothstep((t[-1] - t) / 0.5)
    sway = rng.uniform(0.002, 0.008) * np.sin(2 * np.pi * rng.uniform(0.15, 0.35) * t + rng.uniform(0, 6.3))
    sway *= smoothstep(t / 0.5) * smoothstep((t[-1] - t) / 0.5)
    pelvis = np.repeat(state.pelvis[None], n, 0)
    pelvis[:, :2] += lat * (shift + sway)[:, None]
    pelvis[:, 2] -= rng.uniform(0.0, 0.015) * smoothstep(t / 0.6) * smoothstep((t[-1] - t) / 0.6)
    ch["spine_pitch"] = ch["spine_pitch"] + 0.012 * np.sin(2 * np.pi * 0.25 * t)
    ch["spine_roll"] = -1.5 * (shift + sway)
    hy, hp = _look_around(rng, n)
    fade = smoothstep(t / 0.4) * smoothstep((t[-1] - t) / 0.4)
    ch["head_yaw"], ch["head_pitch"] = hy * fade, ch["head_pitch"] + hp * fade
    _arm_pose(body, rng, ch, n, k)
    if scene is not None and any(ch["weight:" + m].any() for m in ARM_MODES) and _arms_hit(
            body, state, ch, n // 2, scene):
        for m in ARM_MODES:                                    # no room: let the arms hang
            ch["weight:" + m][:] = 0.0
    seg = Segment(n=n, pelvis=pelvis, yaw=np.full(n, state.yaw), channels=ch, amps=amps,
                  tag=np.full(n, TAG["idle"]), lifts={}, plants=[])
    return seg, replace(state, pelvis=pelvis[-1].copy())


def _arms_hit(body, state: Stance, ch, frame, scene, margin=0.06) -> bool:
    """Would the elbows or wrists of this standing pose (at `frame`) come within `margin` of a
    solid?"""
    c = Controls.zeros(1)
    c.pelvis[0], c.yaw[0] = state.pelvis, state.yaw
    for key, v in ch.items():
        if key.startswith(("target:", "weight:")):
            (c.arm_target if key.startswith("target:") else c.arm_weight)[key[7:]][0] = v[frame]
        elif hasattr(c, key):
            getattr(c, key)[0] = v[frame]
    for side in range(2):
        c.toe[0, side], c.foot_yaw[0, side] = state.feet[side].toe, state.feet[side].yaw
    x = solve_pose(body, c)[0]
    return bool(points_in_boxes(x[[18, 19, 20, 21]], scene.boxes, -margin).any())


def _arm_pose(body, rng, ch, n, k):
    """A resting arm pose held through the middle of a standing segment."""
    pose = rng.choice(["hang", "hips", "hip", "crossed", "front", "back"], p=[0.35, 0.15, 0.12, 0.16, 0.12, 0.1])
    if pose == "hang" or n < 40:
        return
    w = _ramp(n, 0, n, d_in=int(rng.uniform(12, 20)), d_out=int(rng.uniform(12, 20)))
    hw = body.hip_width / 2
    if pose in ("hips", "hip"):
        mode, tgt = "pelvis", np.array((0.0, hw + 0.1 * k, 0.07 * k))
    elif pose == "crossed":
        mode, tgt = "chest", np.array((0.18 * k, -0.05 * k, -0.16 * k))
    elif pose == "front":
        mode, tgt = "pelvis", np.array((0.2 * k, -0.01, 0.0))
    else:
        mode, tgt = "pelvis", np.array((-0.17 * k, 0.04, 0.03))
    sides = [int(rng.integers(0, 2))] if pose == "hip" else [0, 1]
    for s in sides:
        ch["target:" + mode][:, s] = tgt + (np.array((0.02, 0.0, 0.03)) if (pose == "crossed" and s == 1) else 0.0)
        ch["weight:" + mode][:, s] = w


# ---------------------------------------------------------------------------------------------- sit


@dataclass
class SitPlan:
    seat: Seat
    stand_xy: np.ndarray        # pelvis xy standing in front of the seat (feet below it)
    seated: np.ndarray          # [3] pelvis seated
    recline: float              # seated spine pitch


def plan_sit(body: Body, gait: Gait, scene: Scene, seat: Seat, rng) -> SitPlan | None:
    f = direction(seat.yaw)
    k = body.height / 1.7
    floor = scene.levels[seat.level].z
    d_in = float(np.clip(rng.uniform(0.12, 0.24), 0.08, seat.depth - 0.18))
    hip_z = seat.height + 0.085 * k
    v = hip_z - (floor + body.ankle_height)
    reach = 0.93 * body.leg_length.min()
    back, front = foot_extent(body, 0)
    # Feet this far in front of the seat's edge: heels clear of it, and room for the knees while
    # turning and backing up to it.
    least = d_in + max(back + 0.06, 0.22)
    d_ha = max(body.thigh.min() * rng.uniform(0.7, 1.0), least)
    if d_ha ** 2 + v ** 2 > reach ** 2:
        if reach ** 2 - v ** 2 < least ** 2:
            return None                                   # too high a seat for these legs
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
    hy, hp = _look_around(rng, t_hold, amount=0.6)
    fade = _ramp(t_hold, 0, t_hold, 10, 10)
    ch["head_yaw"][t_down:t_down + t_hold] = hy * fade
    ch["head_pitch"][t_down:t_down + t_hold] += hp * fade
    # Hands: on the thighs while seated, pushing on them to stand up (or resting at the sides).
    w = _ramp(n, int(0.45 * t_down), t_down + t_hold + int(0.85 * t_up), int(0.5 * t_down), int(0.35 * t_up))
    ch["weight:thigh"][:] = w[:, None]
    ch["target:thigh"][:] = (rng.uniform(0.55, 0.85), rng.uniform(0.06, 0.1) * k, rng.uniform(0.0, 0.04))
    ch["elbow_flex"][:] = gait.elbow
    seat = np.zeros(n, bool)
    seat[t_down - 1:t_down + t_hold + 1] = True
    segment = Segment(n=n, pelvis=pelvis, yaw=np.full(n, state.yaw), channels=ch, amps=amps,
                      tag=np.full(n, TAG["sit"]), lifts={}, plants=[], seat=seat,
                      seat_point=np.r_[plan.seated[:2], plan.seat.height])
    return segment, replace(state, pelvis=pelvis[-1].copy())


# ---------------------------------------------------------------------------------------------- touch


@dataclass
class TouchPlan:
    spot: TouchSpot
    stand_xy: np.ndarray
    yaw: float
    hands: tuple                # sides used
    wrists: np.ndarray          # [2, 3] wrist targets
    surface: np.ndarray         # [2, 3] the touched surface points
    lean: float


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
    w = _ramp(n, 0, n, int(0.7 * t_reach), int(0.8 * t_rel))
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


# ---------------------------------------------------------------------------------------------- step up


@dataclass
class StepPlan:
    step: StepUp
    stand_xy: np.ndarray
    yaw: float
    top_ankles: np.ndarray      # [2, 2]
    turn: bool                  # turn round on top and step down forwards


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
    st = plan.step
    lead = int(rng.integers(0, 2))
    out = []
    # Up: lead foot, then the other beside it; the pelvis rises as the weight transfers.
    t1 = int(rng.uniform(4, 9))
    s1 = int(rng.uniform(14, 20))
    t2 = t1 + s1 + int(rng.uniform(6, 12))
    s2 = int(rng.uniform(13, 18))
    n_up = t2 + s2 + int(rng.uniform(6, 12))
    feet = list(state.feet)
    plants, lifts = [], {}
    for side, lift, land in ((lead, t1, t1 + s1), (1 - lead, t2, t2 + s2)):
        toe = foot_target(body, side, plan.top_ankles[side], plan.yaw + (gait.toe_out * 0.5) * (1 - 2 * side), st.top)
        p = Plant(side=side, land=land, lift=NEVER, toe=toe, yaw=float(feet[side].yaw + wrap(
            plan.yaw + gait.toe_out * 0.5 * (1 - 2 * side) - feet[side].yaw)), ground=st.top,
            heel_strike=0.0, toe_off=gait.toe_off * 0.5, clearance=0.05 + gait.clearance)
        lifts[side] = lift
        plants.append(p)
        feet[side] = p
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
    up_state = Stance(pelvis=pelvis[-1].copy(), yaw=state.yaw, level=state.level, feet=feet, exit=state.exit)
    out.append((seg, up_state))
    # A moment up there.
    hold, st2 = idle(body, gait, up_state, rng, rng.uniform(1.5, 4.0), scene)
    hold.tag[:] = TAG["step_up"]
    out.append((hold, st2))
    cur = st2
    down_yaw = plan.yaw
    if plan.turn:
        route = Route(xy=np.repeat(cur.pelvis[None, :2], 2, 0), heading=np.zeros(2), curvature=np.zeros(2))
        turned, st3 = walk_segment(body, gait, scene, cur, route, 0.5, plan.yaw + np.pi, rng)
        ok = all(abs(float(scene.surface_height(ankle_xy_of(body, p), st.top + 0.02)) - st.top) < 1e-6
                 and abs(float(scene.surface_height(p.toe[:2], st.top + 0.02)) - st.top) < 1e-6
                 for p in turned.plants)
        if ok:
            turned.tag[:] = TAG["step_up"]
            out.append((turned, st3))
            cur = st3
            down_yaw = plan.yaw + np.pi
    # Down: backwards onto where the feet were, or forwards off the near edge after the turn.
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
    feet = list(cur.feet)
    plants, lifts = [], {}
    for side, lift, land in ((first, t1, t1 + s1), (1 - first, t2, t2 + s2)):
        fy = down_yaw + gait.toe_out * (1 - 2 * side)
        toe = foot_target(body, side, base + lat * gait.foot_sep * (1 - 2 * side), fy, floor)
        p = Plant(side=side, land=land, lift=NEVER, toe=toe, yaw=float(feet[side].yaw + wrap(fy - feet[side].yaw)),
                  ground=floor, heel_strike=0.0, toe_off=0.0, clearance=0.04 + gait.clearance)
        lifts[side] = lift
        plants.append(p)
        feet[side] = p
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
    out.append((seg, Stance(pelvis=pelvis[-1].copy(), yaw=cur.yaw, level=state.level, feet=feet, exit=exit_xy)))
    return out
