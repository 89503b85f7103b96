"""Walking: a route and a speed become footsteps and a pelvis track.

The pelvis follows the route (arc length from the speed profile, turning in place first/last when
the heading must change a lot). A gait phase advances at a cadence set by speed and body size;
step k lands at phase k and is placed under where the pelvis will be at that foot's mid-stance
(plus the lateral foot offset), so steps lengthen with speed and rotate through turns. On a stair
flight the steps snap onto the treads, one tread per step (or both feet on each tread for a
"step-to" gait). Stops end with the feet side by side.

Times are frames at 30 fps; positions world (Z up, metres); angles radians.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .character import Body
from .feet import NEVER, SWING_PEAK, Plant, minimum_jerk, smoothstep
from .locomotion import (
    RUN_BOB,
    Gait,
    Segment,
    Stance,
    ankle_xy_of,
    foot_extent,
    foot_target,
    run_share,
    run_step_length,
    swing_periods,
    wrap,
)
from .paths import FPS, MIN_ROUTE, Route, at, speed_profile, timing
from .scenes import CEILING, FLOOR, Flight, Scene, points_in_boxes

MAX_FOOT_SPEED = 5.4        # m/s, peak of a swing (real feet reach ~3.5x walking speed)...
RUN_FOOT_SPEED = 2.6        # ...and at least this x the body's speed when running


def _tread_of(fl: Flight, along):
    """0 below the first riser, k on tread k, risers on the upper floor."""
    if along < 0:
        return 0
    if along > fl.length:
        return fl.risers
    return int(min(along // fl.run + 1, fl.risers - 1))


def _snap(body, side, fl: Flight, up: bool, ankle_xy, k_feet, step_to, toe_out):
    """Place a step of a stair flight: (ankle_xy, yaw, ground, tread) or None when the step is
    not on the flight."""
    back, front = foot_extent(body, side)
    a = fl.along(ankle_xy)
    k_self, k_other = k_feet[side], k_feet[1 - side]
    if up:
        if a + front < -0.05 or min(k_feet) >= fl.risers:
            return None
        k = (k_other if k_other > k_self else k_self + 1) if step_to else max(k_feet) + 1
        k = min(k, fl.risers)
    else:
        if a - front > fl.length + 0.05 or max(k_feet) <= 0:       # toes still short of the top
            return None
        k = (k_other if k_other < k_self else k_self - 1) if step_to else min(k_feet) - 1
        k = max(k, 0)
    # Along the flight the foot spans [ankle - back, ankle + front] going up, and
    # [ankle - front, ankle + back] going down (toes point down the flight).
    length = back + front
    if k == 0:
        a_new = min(a, -0.05 - back)                  # heel clear of the first riser
    elif k == fl.risers:
        a_new = max(a, fl.length + 0.05 + back)       # heel clear of the top nosing
    else:
        lo, hi = (k - 1) * fl.run, k * fl.run
        if length <= fl.run - 0.05:
            a_new = 0.5 * (lo + hi) + (-0.5 if up else 0.5) * (front - back)
        elif up:
            a_new = hi - 0.025 - front                # forefoot on the tread, heel over the nosing
        else:
            a_new = hi - 0.025 - back                 # heel at the back, toes over the nosing
    lateral = np.array((-fl.axis[1], fl.axis[0]))
    off = float(np.clip((np.asarray(ankle_xy) - fl.bottom) @ lateral, -fl.width / 2 + 0.1, fl.width / 2 - 0.1))
    xy = fl.bottom + fl.axis * a_new + lateral * off
    heading = np.arctan2(fl.axis[1], fl.axis[0]) + (0.0 if up else np.pi)
    yaw = heading + (0.5 * toe_out if side == 0 else -0.5 * toe_out)
    ground = fl.z0 + min(k, fl.risers) * fl.rise
    return xy, yaw, ground, k


def _foot_clear(body: Body, side: int, ankle_xy, yaw, ground, boxes) -> bool:
    """Is a flat foot here clear (by 3 cm) of every solid that reaches its height (walls at a
    door, table legs, the side of a box)?"""
    back, front = foot_extent(body, side)
    d = np.array((np.cos(yaw), np.sin(yaw)))
    xy = np.asarray(ankle_xy) + d[None] * np.array([-back, 0.0, front])[:, None]
    pts = np.concatenate([np.c_[xy, np.full(3, ground + h)] for h in (0.02, 0.1)])
    near = boxes[(boxes[:, 2] < ground + 0.15) & (boxes[:, 5] > ground + 0.005)]
    grown = near + np.array([-0.03, -0.03, 0.0, 0.03, 0.03, 0.0])
    return not points_in_boxes(pts, grown).any()


@dataclass
class _RootTrack:
    """The pelvis path of a walk, frame by frame (n_max frames, of which the root moves in n_root)."""
    n_root: int
    t: np.ndarray               # [n_max] frame numbers
    s: np.ndarray               # [n_max] arc length along the route (m)
    xy: np.ndarray              # [n_max, 2]
    yaw: np.ndarray             # [n_max]
    vel: np.ndarray             # [n_max] m/s along the route
    acc: np.ndarray
    omega: np.ndarray           # [n_max] yaw rate (rad/s)
    d1: float                   # the closing turn (rad) and the frame it starts
    t1_start: float
    on_stairs: np.ndarray       # [n_max] bool: on a flight or its approach / exit
    on_flight: np.ndarray       # [n_max] bool: on the treads
    phase: np.ndarray           # [n_max] step phase: foot i lands at phase 0.9 + i


def walk(body: Body, gait: Gait, scene: Scene, state: Stance, route: Route, speed: float,
         final_yaw: float | None, rng: np.random.Generator, tag_walk: int, tag_stairs: int,
         turn_early: float = 0.8) -> tuple[Segment, Stance]:
    """Walk the route from `state` (standing) to its end, then face final_yaw, and stop.
    `turn_early`: fraction of the final turn made while still moving (backing up to a seat)."""
    track = _root_track(body, gait, state, route, speed, final_yaw, turn_early)
    feet, lifts, plants, last_land = _footsteps(body, gait, scene, state, route, track, rng)
    n = min(max(track.n_root, last_land + int(0.2 * FPS)), len(track.t))
    seg, ground_ref = _walk_tracks(body, gait, state, route, track, lifts, plants, n, tag_walk, tag_stairs)
    end = Stance(pelvis=seg.pelvis[-1].copy(), yaw=float(seg.yaw[-1]),
                 level=scene.level_at(np.r_[track.xy[n - 1], ground_ref[-1] + 0.01]), feet=feet)
    return seg, end


def _root_track(body: Body, gait: Gait, state: Stance, route: Route, speed: float, final_yaw: float | None,
                turn_early: float) -> _RootTrack:
    """Speed profile, turns at the start (in place when large) and the end, and the step phase."""
    stair_speed = min([fl.run * gait.stair_cadence * (1.0 if up else 0.85) * (0.5 if gait.step_to else 1.0)
                       for _, _, fl, up in route.stairs] or [speed])
    v = speed_profile(route, speed, gait.accel, gait.decel, gait.lateral, stair_speed)
    s_move = timing(route, v)
    moving = route.length >= MIN_ROUTE
    d0 = wrap(route.heading[0] - state.yaw) if moving else 0.0
    d1 = wrap(final_yaw - (route.heading[-1] if moving else state.yaw)) if final_yaw is not None else 0.0
    t_turn0 = (abs(d0) / gait.turn_rate + 0.3) * FPS if abs(d0) > 0.5 else 0.5 * FPS
    t_turn1 = (abs(d1) / gait.turn_rate + 0.3) * FPS if abs(d1) > 0.5 else 0.5 * FPS
    t_walk = int(0.1 * t_turn0) if abs(d0) > 0.5 else 0
    t1_start = max(t_walk + len(s_move) - turn_early * t_turn1, 0.0)
    n_root = int(max(t_walk + len(s_move), t1_start + t_turn1)) + 1
    n_max = n_root + int(4 * FPS)
    t = np.arange(n_max, dtype=float)
    s = np.concatenate([np.zeros(t_walk), s_move, np.full(n_max - t_walk - len(s_move), s_move[-1])])
    xy, heading = at(route, s)
    if not moving:
        heading = np.full(n_max, state.yaw)
        xy = np.repeat(state.pelvis[None, :2], n_max, 0)
    else:
        heading = heading - heading[0] + state.yaw + d0           # continuous with the start yaw
    w0 = smoothstep(t / max(t_turn0, 1.0))
    w1 = smoothstep((t - t1_start) / max(t_turn1, 1.0))
    yaw = heading - (1 - w0) * d0 + w1 * d1
    vel = np.gradient(s) * FPS
    acc = np.gradient(vel) * FPS
    omega = np.gradient(yaw) * FPS
    on_stairs = np.zeros(n_max, bool)
    for s0, s1, fl, up in route.stairs:
        # The flight and the approach to / exit from it (steps are adjusted, eyes down).
        on_stairs |= (s >= s0 - 0.6) & (s <= s1 + 0.6)
    on_flight, phase = _step_phase(body, gait, route, s, vel, omega)
    return _RootTrack(n_root=n_root, t=t, s=s, xy=xy, yaw=yaw, vel=vel, acc=acc, omega=omega, d1=d1,
                      t1_start=t1_start, on_stairs=on_stairs, on_flight=on_flight, phase=phase)


def _step_phase(body: Body, gait: Gait, route: Route, s, vel, omega) -> tuple[np.ndarray, np.ndarray]:
    """(on the treads [n] bool, step phase [n]) from the cadence: steps lengthen with speed (and
    stature); turning in place still needs steps; stairs set their own cadence."""
    n_max = len(s)
    walk_len = gait.step_scale * body.height * np.clip(vel / 1.3, 0.05, 2.0) ** 0.55
    r = run_share(body, vel)
    step_len = (1 - r) * walk_len + r * run_step_length(body, vel)
    cadence = np.maximum(vel / np.maximum(step_len, 1e-3), gait.cadence_min * np.minimum(
        1.0, np.maximum(vel / 0.3, np.abs(omega) / 0.6)))
    on_flight = np.zeros(n_max, bool)
    stair_cadence = np.zeros(n_max)
    for s0, s1, fl, up in route.stairs:
        on = (s >= s0 + 0.25) & (s <= s1 - 0.25)
        on_flight |= on
        # Going down each swing drops two risers: a little slower than going up.
        stair_cadence[on] = gait.stair_cadence * (1.0 if up else 0.85)
    cadence = np.where(on_flight, stair_cadence, cadence)
    cadence = np.maximum(cadence, gait.cadence_min)
    return on_flight, np.r_[0.0, np.cumsum(cadence[:-1] / FPS)]


def _footsteps(body: Body, gait: Gait, scene: Scene, state: Stance, route: Route, track: _RootTrack, rng):
    """Left and right steps along the track until the pelvis has stopped with both feet beside each
    other. Returns (feet at the end, lift frame of each foot's first plant, new plants, last landing)."""
    t, phase, n_root, xy, yaw = track.t, track.phase, track.n_root, track.xy, track.yaw

    def time_at(ph):
        return float(np.interp(ph, phase, t))

    final_xy = xy[n_root - 1]
    final_heading = yaw[n_root - 1]
    final_toe = []
    for side in range(2):
        lat_f = np.array((-np.sin(final_heading), np.cos(final_heading))) * gait.foot_sep * (1 - 2 * side)
        final_toe.append(foot_target(body, side, final_xy + lat_f, final_heading + gait.toe_out * (1 - 2 * side), 0.0))
    feet = [replace(state.feet[0]), replace(state.feet[1])]
    own = [False, False]
    solids = scene.boxes[~np.isin(scene.kind, (FLOOR, CEILING))]
    lifts, plants = {}, []
    last_land = -1
    d0 = wrap(route.heading[0] - state.yaw) if route.length >= MIN_ROUTE else 0.0
    first = 0 if (d0 > 0.3 or (abs(d0) <= 0.3 and rng.random() < 0.5)) else 1
    k_feet = {}
    for i in range(200):
        side = (first + i) % 2
        land_ph = 0.9 + i
        t_land = int(round(time_at(land_ph)))
        # Walking, a foot swings for less than a step period (both feet down in between); running, for
        # more (both feet in the air: the flight), and it lands nearer under the body.
        v_land = float(np.interp(t_land, t, track.vel))
        r = float(run_share(body, v_land))
        swing = float(swing_periods(body, v_land))
        t_lift = int(round(time_at(land_ph - swing)))
        t_mid = time_at(land_ph + 1.02 - swing / 2)       # mid-stance: where the foot goes under the body
        if land_ph > phase[-1]:
            break
        # (plants from earlier behaviours landed before this walk began: frame 0 is their floor)
        t_lift = max(t_lift, (last_land + 1) if r < 0.5 else 0, (feet[side].land + 3) if own[side] else 0)
        t_land = max(t_land, t_lift + 7)
        cur = feet[side]
        ankle, fyaw, ground, snapped = _foot_place(body, gait, scene, route, track, feet, k_feet, side, t_mid,
                                                   solids)
        toe = foot_target(body, side, ankle, fyaw, ground)
        # A long step in a short swing would whip the foot: lift earlier (less double support)
        # so the swing's peak speed stays under MAX_FOOT_SPEED.
        # (Stricter between levels: there the knee travels further than the foot.)
        top = max(MAX_FOOT_SPEED, RUN_FOOT_SPEED * r * v_land)
        top *= 0.7 if abs(ground - cur.ground) > 0.05 else 1.0
        t_min = SWING_PEAK * np.linalg.norm(toe - cur.toe) / top * FPS
        if t_land - t_lift < t_min:
            t_lift = max(int(np.floor(t_land - t_min)), (last_land + 1) if r < 0.5 else 0,
                         (cur.land + 3) if own[side] else 0)
            t_land = max(t_land, int(np.ceil(t_lift + t_min)))
        moved = np.linalg.norm(toe - cur.toe) > 0.03 or abs(wrap(fyaw - cur.yaw)) > 0.15
        done_root = t_mid >= n_root - 1
        if moved or (snapped and np.linalg.norm(toe - cur.toe) > 0.005):
            new = _plant(gait, track, cur, side, t_land, toe, fyaw, ground)
            if own[side]:
                cur.lift = t_lift
            else:
                lifts[side] = t_lift
            plants.append(new)
            feet[side] = new
            own[side] = True
            last_land = t_land
        if done_root and all(np.linalg.norm(feet[k].toe[:2] - final_toe[k][:2]) < 0.04 for k in range(2)):
            break                     # the pelvis has stopped and both feet are beside each other
    return feet, lifts, plants, last_land


def _foot_place(body: Body, gait: Gait, scene: Scene, route: Route, track: _RootTrack, feet, k_feet, side: int,
                t_mid: float, solids) -> tuple[np.ndarray, float, float, bool]:
    """(ankle xy, foot yaw, ground height, snapped to a tread) of a step of `side` landing beside the
    pelvis at frame t_mid; on a flight the foot goes onto a tread, elsewhere clear of the solids."""
    n_root = track.n_root
    tm = min(int(round(t_mid)), n_root - 1)
    p_xy, p_yaw = track.xy[tm], track.yaw[tm]
    lat = np.array((-np.sin(p_yaw), np.cos(p_yaw))) * (gait.foot_sep if side == 0 else -gait.foot_sep)
    ankle = p_xy + lat
    fyaw = p_yaw + (gait.toe_out if side == 0 else -gait.toe_out)
    ground = float(scene.surface_height(ankle, feet[side].ground + 0.3))
    snapped = False
    s_mid = float(np.interp(min(t_mid, n_root - 1), track.t, track.s))
    for s0, s1, fl, up in route.stairs:
        if not (s0 - 0.6 <= s_mid <= s1 + 0.6):
            continue
        key = id(fl)
        if key not in k_feet:
            k_feet[key] = [_tread_of(fl, fl.along(ankle_xy_of(body, f))) for f in feet]
        got = _snap(body, side, fl, up, ankle, k_feet[key], gait.step_to, gait.toe_out)
        if got is not None:
            ankle, fyaw, ground, k = got
            k_feet[key][side] = k
            snapped = True
        break
    if not snapped and not _foot_clear(body, side, ankle, fyaw, ground, solids):
        # Cutting a corner (a door jamb): bring the foot in under the pelvis line.
        for pull in (0.5, 1.0):
            cand = ankle + (p_xy - ankle) * pull
            if _foot_clear(body, side, cand, fyaw, ground, solids) or pull == 1.0:
                ankle = cand
                break
    return ankle, fyaw, ground, snapped


def _plant(gait: Gait, track: _RootTrack, cur: Plant, side: int, t_land: int, toe, fyaw: float,
           ground: float) -> Plant:
    """The next plant of a foot, its heel strike, toe off and clearance scaled by the walking speed."""
    sc = float(np.clip(np.interp(t_land, track.t, track.vel) / 1.3, 0.0, 1.2))
    rise = ground - cur.ground
    return Plant(side=side, land=t_land, lift=NEVER, toe=toe, yaw=float(cur.yaw + wrap(fyaw - cur.yaw)),
                 ground=ground, heel_strike=gait.heel_strike * sc * (0.3 if rise > 0.05 else 1.0),
                 toe_off=gait.toe_off * max(sc, 0.2),
                 clearance=gait.clearance * (0.6 + 0.4 * sc) + (0.03 if abs(rise) > 0.05 else 0.0))


def _support_height(state: Stance, lifts: dict, plants: list[Plant], n: int) -> np.ndarray:
    """[2, n] the surface height under each foot, eased across its swings."""
    support = np.zeros((2, n))
    for side in range(2):
        seq = [state.feet[side]] + [p for p in plants if p.side == side]
        lift0 = lifts.get(side, NEVER)
        ends = [lift0] + [p.lift for p in seq[1:]]
        g = np.full(n, seq[0].ground)
        for a, b, a_lift in zip(seq[:-1], seq[1:], ends[:-1]):
            tt = np.arange(n)
            u = (tt - a_lift) / max(b.land - a_lift, 1)
            g = np.where(tt > a_lift, a.ground + (b.ground - a.ground) * minimum_jerk(u), g)
        support[side] = g
    return support


def _swing_envelope(lifts: dict, plants: list[Plant], n: int) -> np.ndarray:
    """[n] 0 standing, 1 while the feet take steps (smoothed): scales the gait's oscillations."""
    swinging = np.zeros(n)
    for side in range(2):
        seq = [p for p in plants if p.side == side]
        prev_lift = lifts.get(side)
        for p in seq:
            if prev_lift is not None:
                swinging[max(prev_lift, 0):min(p.land, n)] = 1.0
            prev_lift = p.lift if p.lift < NEVER else None
    return np.clip(_smooth(swinging, 8.0) * 1.6, 0.0, 1.0)


def _walk_tracks(body: Body, gait: Gait, state: Stance, route: Route, track: _RootTrack, lifts, plants, n: int,
                 tag_walk: int, tag_stairs: int) -> tuple[Segment, np.ndarray]:
    """The walk's Segment over its first n frames (pelvis on the mean support height, upper-body
    channels and gait amplitudes), and that ground reference [n]."""
    pelvis_xy = track.xy[:n]
    yaw = track.yaw[:n]
    vel, acc, omega = track.vel[:n], track.acc[:n], track.omega[:n]
    s = track.s
    # Ground under the body: each foot's surface height, eased across its swings, averaged.
    support = _support_height(state, lifts, plants, n)
    ground_ref = _smooth(support.mean(0), 6.0)
    env = _swing_envelope(lifts, plants, n)
    stairs_n = track.on_stairs[:n] | (np.abs(_smooth(support.mean(0), 1.0) - ground_ref) > 0.02)
    vs = np.clip(vel / 1.3, 0.3, 1.3)
    run = run_share(body, vel)
    heading_ahead = np.interp(np.minimum(np.arange(n) + 20, n - 1), np.arange(n), yaw)
    up_flag = np.zeros(n)
    for s0, s1, fl, up in route.stairs:
        up_flag[(s[:n] >= s0) & (s[:n] <= s1)] = 1.0 if up else -1.0
    stair_w = _smooth(np.abs(up_flag) * track.on_flight[:n], 8.0)
    ch = {
        "pitch": np.full(n, gait.pelvis_tilt),
        "roll": np.zeros(n),
        "spine_pitch": gait.lean + 0.05 * np.clip(vel, 0, 2) + 0.06 * run + np.clip(0.06 * acc, -0.08, 0.08)
        + stair_w * np.where(up_flag > 0, 0.12, 0.05),
        "spine_roll": np.clip(-0.04 * vel * omega, -0.15, 0.15),
        "spine_twist": np.zeros(n),
        "head_yaw": np.clip(0.5 * (heading_ahead - yaw), -0.5, 0.5),
        "head_pitch": gait.head_pitch + 0.25 * stair_w,
        "arm_flex": np.full((n, 2), gait.arm_base),
        "arm_abduct": np.full((n, 2), gait.arm_abduct),
        "elbow_flex": np.repeat((gait.elbow + 0.25 * env * np.minimum(vel / 1.5, 1.0) + 0.8 * run)[:, None], 2, 1),
    }
    # The bob's sign: walking, the pelvis is highest between landings (over the stance leg); running,
    # lowest there (the stance knee bends) and highest around the landings (the flight).
    amps = {"swing": gait.arm_swing * env * (vs + 0.4 * run), "rot": gait.pelvis_rot * env * vs,
            "sway": gait.sway * env * (1 - 0.5 * run), "bob": env * ((1 - run) * gait.bob * vs - run * RUN_BOB),
            "roll": gait.hip_drop * env}
    z = ground_ref + body.pelvis_height - 0.012 * env - 0.03 * stair_w - 0.03 * run
    seg = Segment(n=n, pelvis=np.concatenate([pelvis_xy, z[:, None]], 1), yaw=yaw, channels=ch, amps=amps,
                  tag=np.where(stairs_n, tag_stairs, tag_walk), lifts=lifts, plants=plants)
    seg.final_turn = int(min(track.t1_start, n)) if abs(track.d1) > 0.5 else n
    return seg, ground_ref


def _smooth(x, sigma):
    r = int(3 * sigma) + 1
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    return np.convolve(np.pad(x, r, mode="edge"), k / k.sum(), mode="valid")
