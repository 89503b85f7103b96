"""Feet: from footstep plants to per-frame foot controls, and the pelvis height the legs allow.

A plant is a foot resting flat on a surface from frame `land` to frame `lift`. While planted, a
foot may roll: about the heel (toes up, just after landing) or about the foot joint (heel up,
before lifting off), by the least angle that lets the leg reach the hip, and at least by the
gait's heel-strike / toe-off angles. Between plants the foot swings along a minimum-jerk arc lifted
clear of every surface under it (stair nosings, box edges).

Contact states per foot and frame: SWING, FLAT (ankle and foot joint still), TOE (heel up: only
the foot joint still), HEEL (toes up: neither joint still).

Times are frame indices at 30 fps; positions world (Z up, metres); angles radians.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .character import Body
from .kinematics import apply, foot_frame
from .scenes import points_in_boxes

SWING, FLAT, TOE, HEEL = range(4)
LEG_REACH = 0.993          # the hip stays within this fraction of the leg length (knee never locks)
_ALPHA_MAX, _BETA_MAX = 0.95, 0.45
_ALPHAS = np.linspace(0.0, _ALPHA_MAX, 64)
_BETAS = np.linspace(0.0, _BETA_MAX, 32)
NEVER = 10 ** 7            # lift frame of a foot that stays planted


@dataclass
class Plant:
    side: int               # 0 left, 1 right
    land: int               # first frame on the surface
    lift: int               # last frame on the surface
    toe: np.ndarray         # [3] foot joint when flat (z = surface + foot height)
    yaw: float
    ground: float           # surface height
    heel_strike: float = 0.0    # toes-up angle at landing (rad)
    toe_off: float = 0.0        # heel-up angle at lift-off (rad)
    clearance: float = 0.05     # swing height over the higher end (m), for the swing INTO this plant


def minimum_jerk(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10 - 15 * u + 6 * u * u)


def _trapezoid_table(ramp=0.3, n=2001):
    u = np.linspace(0.0, 1.0, n)
    v = _smoothstep(u / ramp) * _smoothstep((1 - u) / ramp)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]))])
    return u, s / s[-1], float(v.max() / (s[-1] / (n - 1)))


def _smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


_TRAP_U, _TRAP_S, SWING_PEAK = _trapezoid_table()


def swing_profile(u):
    """Progress 0 -> 1 of a foot swing: speed ramps up and down over 30 % of the swing each way
    and is flat between, like a real foot (peak speed SWING_PEAK ~ 1.43 x the mean, where a
    minimum-jerk profile would reach 1.875 x)."""
    return np.interp(np.clip(u, 0.0, 1.0), _TRAP_U, _TRAP_S)


def smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


def _stance_ranges(plants, n):
    """Per foot: [F] index of the plant in stance at each frame (-1 in swing)."""
    idx = -np.ones((2, n), int)
    for side in range(2):
        for k, p in enumerate(plants[side]):
            a, b = max(p.land, 0), min(p.lift, n - 1)
            if b >= a:
                idx[side, a:b + 1] = k
    return idx


def _pivot_candidates(body: Body, side: int, toe, yaw):
    """Ankle positions for every heel-up angle [n, A, 3] and toes-up angle [n, B, 3]."""
    v = body.ankle_to_foot[side]
    heel_off = body.heel[side]
    r_a = foot_frame(yaw[:, None], _ALPHAS[None, :])                      # [n, A, 3, 3]
    ank_a = toe[:, None] - apply(r_a, v)
    flat_ankle = toe - apply(foot_frame(yaw, 0.0 * yaw), v)
    heel = flat_ankle + apply(foot_frame(yaw, 0.0 * yaw), heel_off)
    r_b = foot_frame(yaw[:, None], -_BETAS[None, :])
    ank_b = heel[:, None] - apply(r_b, heel_off)
    return ank_a, ank_b, heel


def pelvis_height_limit(body: Body, plants, pelvis_xy, yaw, n) -> np.ndarray:
    """[F] highest pelvis z at which every planted foot can still reach its hip, allowing the foot
    to roll (inf where no foot is planted)."""
    limit = np.full(n, np.inf)
    idx = _stance_ranges(plants, n)
    hip_off = body.offsets[[1, 2]]
    for side in range(2):
        frames = np.nonzero(idx[side] >= 0)[0]
        if len(frames) == 0:
            continue
        ps = [plants[side][k] for k in idx[side, frames]]
        toe = np.array([p.toe for p in ps])
        fyaw = np.array([p.yaw for p in ps])
        ank_a, ank_b, _ = _pivot_candidates(body, side, toe, fyaw)
        ank = np.concatenate([ank_a, ank_b], 1)                           # [n, C, 3]
        c, s = np.cos(yaw[frames]), np.sin(yaw[frames])
        hx = pelvis_xy[frames, 0] + c * hip_off[side, 0] - s * hip_off[side, 1]
        hy = pelvis_xy[frames, 1] + s * hip_off[side, 0] + c * hip_off[side, 1]
        d2 = (hx[:, None] - ank[..., 0]) ** 2 + (hy[:, None] - ank[..., 1]) ** 2
        reach = LEG_REACH * body.leg_length[side]
        top = ank[..., 2] + np.sqrt(np.maximum(reach * reach - d2, 0.0))
        top = np.where(d2 < reach * reach, top, ank[..., 2] + 0.05)       # out of reach: crouch
        limit[frames] = np.minimum(limit[frames], top.max(1) + body.hip_below_pelvis)
    return limit


def lower_to_limit(z: np.ndarray, limit: np.ndarray, margin=0.005) -> np.ndarray:
    """Lower a pelvis height track smoothly so it stays under `limit` (the dip is spread over a
    few frames so the pelvis never jerks)."""
    deficit = np.maximum(z - (limit - margin), 0.0)
    deficit[~np.isfinite(deficit)] = 0.0
    if not deficit.any():
        return z
    r = 5
    pad = np.pad(deficit, r, mode="edge")
    wide = np.max(np.stack([pad[i:i + len(z)] for i in range(2 * r + 1)]), 0)
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / 2.0) ** 2)
    smooth = np.convolve(np.pad(wide, r, mode="edge"), k / k.sum(), mode="valid")
    return np.minimum(z - np.maximum(smooth, deficit), limit - margin)


def _stance_pose(body, side, plants, idx_side, hips_side, frames):
    """Foot controls on stance frames: toe [n, 3], pitch [n], state [n]."""
    ps = [plants[k] for k in idx_side[frames]]
    toe = np.array([p.toe for p in ps])
    yaw = np.array([p.yaw for p in ps])
    hip = hips_side[frames]
    ank_a, ank_b, heel = _pivot_candidates(body, side, toe, yaw)
    reach = LEG_REACH * body.leg_length[side]

    def least(ank, angles):
        """Smallest angle whose ankle is within reach of the hip (linear between samples; the
        largest angle when none reaches: the pelvis limit is what keeps that rare)."""
        g = np.linalg.norm(ank - hip[:, None], axis=-1) - reach          # [n, K]
        ok = g <= 0
        first = np.where(ok.any(1), ok.argmax(1), len(angles) - 1)
        prev = np.maximum(first - 1, 0)
        rows = np.arange(len(first))
        g0, g1 = g[rows, prev], g[rows, first]
        t = np.where((first > 0) & (g0 > g1), g0 / np.maximum(g0 - g1, 1e-12), 1.0)
        t = np.where(ok.any(1), np.clip(t, 0.0, 1.0), 1.0)
        return np.where(first == 0, 0.0, angles[prev] + t * (angles[first] - angles[prev]))

    need_a = least(ank_a, _ALPHAS)
    need_b = least(ank_b, _BETAS)
    t = frames.astype(float)
    land = np.array([p.land for p in ps], float)
    lift = np.array([p.lift for p in ps], float)
    # Gait style: heel strike eases out over 4 frames, toe-off builds over the last 6.
    strike = np.array([p.heel_strike for p in ps]) * (1 - smoothstep((t - land) / 4.0))
    off = np.array([p.toe_off for p in ps]) * smoothstep((t - (lift - 6.0)) / 6.0)
    a = np.maximum(need_a, off)
    b = np.maximum(need_b, strike)
    # Both cannot hold at once: the hip ahead of the ankle wants the heel up, behind wants toes up.
    fwd = np.stack([np.cos(yaw), np.sin(yaw)], -1)
    ahead = np.sum((hip[:, :2] - ank_a[:, 0, :2]) * fwd, -1) > 0
    use_a = np.where((a > 0) & (b > 0), ahead | (off > strike), a > 0)
    a = np.where(use_a, a, 0.0)
    b = np.where(use_a, 0.0, b)
    pitch = a - b
    # Toes up: the foot turns about the heel, so the foot joint rises.
    r_b = foot_frame(yaw, -b)
    ank_heel = heel - apply(r_b, body.heel[side])
    toe_heel = ank_heel + apply(r_b, body.ankle_to_foot[side])
    toe_out = np.where((b > 0)[:, None], toe_heel, toe)
    state = np.where(a > 0, TOE, np.where(b > 0, HEEL, FLAT))
    return toe_out, yaw, pitch, state


def foot_tracks(body: Body, plants, hips: np.ndarray, surface, obstacles: np.ndarray | None = None):
    """Per-frame foot controls for both feet.

    plants: (left list, right list) of Plant, sorted, non-overlapping; hips [F, 2, 3];
    surface(xy [..., 2], below [...]) -> walkable height; obstacles [K, 6]: solids a swinging
    foot must pass around (walls, furniture). Returns toe [F, 2, 3], yaw [F, 2], pitch [F, 2],
    state [F, 2].
    """
    n = len(hips)
    idx = _stance_ranges(plants, n)
    toe = np.zeros((n, 2, 3))
    yaw = np.zeros((n, 2))
    pitch = np.zeros((n, 2))
    state = np.full((n, 2), SWING)
    for side in range(2):
        frames = np.nonzero(idx[side] >= 0)[0]
        if len(frames):
            t, y, p, s = _stance_pose(body, side, plants[side], idx[side], hips[:, side], frames)
            toe[frames, side], yaw[frames, side], pitch[frames, side], state[frames, side] = t, y, p, s
        for a, b in zip(plants[side][:-1], plants[side][1:]):
            f = np.arange(max(a.lift + 1, 0), min(b.land, n))
            if len(f) == 0:
                continue
            if not (0 <= a.lift < n and 0 <= b.land < n):
                raise ValueError("a swing must start and end inside the sequence")
            _swing(body, side, a, b, toe, yaw, pitch, f, surface, hips[f, side], obstacles)
    return toe, yaw, pitch, state


def _swing(body, side, a: Plant, b: Plant, toe, yaw, pitch, f, surface, hip, obstacles):
    """Fill frames f (between a.lift and b.land) with a foot arc from plant a to plant b,
    bent in towards the hip where the straight arc would clip an obstacle (a door jamb)."""
    t0, t1 = a.lift, b.land
    u = (f - t0) / float(t1 - t0)
    p0, p1 = toe[t0, side], toe[t1, side]
    th0, th1 = pitch[t0, side], pitch[t1, side]
    y0 = yaw[t0, side]
    y1 = y0 + (yaw[t1, side] - y0 + np.pi) % (2 * np.pi) - np.pi
    rise = b.ground - a.ground
    # Up a step the foot rises first and travels late; down a step it travels first (clearing
    # the nosing) and drops late.
    uh = u ** 1.2 if rise > 0.05 else (u ** 0.8 if rise < -0.05 else u)
    uv = u ** 0.7 if rise > 0.05 else (u ** 1.4 if rise < -0.05 else u)
    m = swing_profile(uh)
    bump = 64.0 * (u * (1 - u)) ** 3
    xy = p0[:2] + (p1[:2] - p0[:2]) * m[:, None]
    z = p0[2] + (p1[2] - p0[2]) * minimum_jerk(uv) + b.clearance * bump
    fy = y0 + (y1 - y0) * m
    # Mid-swing the foot flattens (toes slightly up) on its way from toe-off to heel strike.
    fp = th0 * (1 - smoothstep(u / 0.6)) + th1 * smoothstep((u - 0.4) / 0.6) - 0.08 * bump
    track = np.concatenate([xy, z[:, None]], 1)
    if obstacles is not None and len(obstacles):
        r = foot_frame(fy, fp)
        grown = obstacles + np.array([-0.03, -0.03, -0.01, 0.03, 0.03, 0.01])
        bend = smoothstep(u / 0.35) * smoothstep((1 - u) / 0.35)
        for pull in (0.0, 0.4, 0.8, 1.0):
            t2 = track.copy()
            t2[:, :2] += (hip[:, :2] - track[:, :2]) * (pull * bend)[:, None]
            ank = t2 - apply(r, body.ankle_to_foot[side])
            pts = np.stack([ank + apply(r, body.heel[side]), ank, t2, t2 + apply(r, body.toe_tip[side])], 1)
            if not points_in_boxes(pts.reshape(-1, 3), grown).any():
                break
        track = t2
    # Lift the arc wherever a sole point (heel, ankle, foot joint, toe tip) would come too close
    # to the surface under it (a nosing, a box edge), locally: the lift needed at each frame is
    # spread smoothly over neighbouring frames (~0.1 s), so the foot stays up just while it must,
    # then comes down onto its tread. The clearance wanted fades out near the plants (the foot
    # is leaving or reaching the surface there). Toes bend at the foot joint: with the heel up
    # they stay level instead of digging in.
    r = foot_frame(fy, fp)
    below = np.full(len(f), max(a.ground, b.ground) + 0.02)
    need = np.array([0.012, body.ankle_height * 0.8, body.foot_height + 0.004, 0.008])
    base = np.array([0.0, 0.75 * body.ankle_height, body.foot_height - 0.002, -0.002])
    fade = smoothstep(u / 0.15) * smoothstep((1 - u) / 0.15)
    k = np.arange(len(f))
    spread = np.exp(-0.5 * ((k[:, None] - k[None, :]) / 2.5) ** 2)            # [frame, source]
    for _ in range(2):
        ankle = track - apply(r, body.ankle_to_foot[side])
        tip = track + apply(foot_frame(fy, np.minimum(fp, 0.0)), body.toe_tip[side])
        pts = np.stack([ankle + apply(r, body.heel[side]), ankle, track, tip], 1)
        ground = surface(pts[..., :2].reshape(-1, 2), np.repeat(below, 4)).reshape(len(f), 4)
        deficit = np.maximum((ground + base + (need - base) * fade[:, None] - pts[..., 2]).max(1), 0.0)
        if not deficit.any():
            break
        track[:, 2] += (spread * deficit[None, :]).max(1) * smoothstep(np.minimum(u, 1 - u) / 0.08)
    toe[f, side] = track
    yaw[f, side] = fy
    pitch[f, side] = fp


def gait_phase(plants, n: int) -> np.ndarray:
    """[F] signal in [-1, 1]: +1 when the right foot lands (left arm forward), -1 at left landings,
    eased between landings, 0 far from any step. Drives arm swing and pelvis rotation."""
    events = sorted((p.land, 1.0 if p.side == 1 else -1.0) for side in plants for p in side[1:]
                    if 0 <= p.land < n + 60)
    a = np.zeros(n)
    if not events:
        return a
    t = np.arange(n, dtype=float)
    times = np.array([e[0] for e in events], float)
    signs = np.array([e[1] for e in events])
    gaps = np.diff(times)
    period = np.median(gaps) if len(gaps) else 15.0
    # Pad with a zero before the first and after the last landing (swing starts and ends at rest).
    times = np.r_[times[0] - period, times, times[-1] + period]
    signs = np.r_[0.0, signs, 0.0]
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    span = np.maximum(times[k + 1] - times[k], 1.0)
    w = (1 - np.cos(np.pi * np.clip((t - times[k]) / span, 0, 1))) / 2
    a = signs[k] + (signs[k + 1] - signs[k]) * w
    a[t < times[0]] = 0.0
    a[t > times[-1]] = 0.0
    return a
