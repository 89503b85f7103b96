"""Behaviours other than walking, and what they share: standing channels, head and weight ramps,
walking between them, and standing idle. Sitting, touching and stepping up are in `sitting.py`,
`touching.py` and `stepping.py`.

Each starts from a `Stance` (standing, feet planted), returns a `Segment` of per-frame tracks and
the `Stance` it ends in. Feet stay planted unless the behaviour places new steps (step-up).
Hands go to their targets by arm IK; the pose solver keeps every bone rigid.

Times are frames at 30 fps; world frame Z up, metres; angles radians.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .character import Body
from .feet import minimum_jerk, smoothstep
from .kinematics import ARM_MODES, Controls, solve_pose
from .locomotion import Gait, Segment, Stance
from .paths import FPS
from .scenes import Scene, points_in_boxes
from .timeline import TAG
from .walking import walk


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
    """`locomotion.walk` along a route, tagged walk / stairs, with the hand channels the behaviours use."""
    seg, end = walk(body, gait, scene, state, route, speed, final_yaw, rng, TAG["walk"], TAG["stairs"],
                    turn_early=turn_early)
    return _walk_channels(seg), end


def look_around(rng, n, amount=0.7, hold=(0.8, 2.0)):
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


def ramp(n, t_in, t_out, d_in=15, d_out=15):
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
    hy, hp = look_around(rng, n)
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
    w = ramp(n, 0, n, d_in=int(rng.uniform(12, 20)), d_out=int(rng.uniform(12, 20)))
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
