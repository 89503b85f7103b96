"""What every motion is made of: a character's gait style, the standing `Stance` a behaviour starts and
ends in, and the `Segment` of per-frame tracks it produces; where a foot goes for an ankle position.
Walking itself is `walking.walk`.

Times are frames at 30 fps; positions world (Z up, metres); angles radians.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .character import Body
from .feet import Plant, smoothstep

# Gait by speed: walking, and above a Froude number of RUN_FROUDE running (docs/method.md §10).
RUN_FROUDE = 0.30           # v^2 / (g leg) where the walk turns into a run (1.6 m/s for a 0.85 m leg)
RUN_BLEND = 0.04            # the step length eases from the walker's to the runner's over +- this much
WALK_SWING = (0.84, 0.9)    # a foot's swing in step periods walking, at Froude 0.15 and at the switch
                            # (double support shrinks as walks get faster); > 1 running:
RUN_SWING = (1.25, 1.45)    # running at 2.5 and at 4 m/s (the stance shortens: duty factor 0.37 -> 0.27)
RUN_BOB = 0.035             # m: the pelvis bob amplitude of a run (lowest in mid-stance, highest in flight)


def froude(body: Body, vel) -> np.ndarray:
    return np.asarray(vel, float) ** 2 / (9.81 * float(body.leg_length.mean()))


def run_share(body: Body, vel) -> np.ndarray:
    """0 walking, 1 running: eased over RUN_FROUDE +- RUN_BLEND (the step length and the upper body
    follow it; the footfall pattern switches at its middle, `swing_periods`)."""
    return smoothstep((froude(body, vel) - RUN_FROUDE + RUN_BLEND) / (2 * RUN_BLEND))


def swing_periods(body: Body, vel) -> np.ndarray:
    """How long a foot swings, in step periods, at speed `vel`: a walk's (under one period, less double
    support the faster) below RUN_FROUDE, a run's (over one: a flight phase) above it. Never a blend
    of the two: a foot swinging about one period with no flight leaves the stance legs no reach."""
    walk = np.interp(froude(body, vel), (0.15, RUN_FROUDE), WALK_SWING)
    run = np.interp(vel, (2.5, 4.0), RUN_SWING)
    return np.where(froude(body, vel) < RUN_FROUDE, walk, run)


def run_step_length(body: Body, vel) -> np.ndarray:
    """A running step (m): 0.55 x stature at 2.5 m/s, growing 0.167 x stature per m/s (about 1.1 m at
    3 m/s and 1.4 m at 4 m/s for 1.75 m), the cadence rising from ~2.6 to ~2.9 steps/s."""
    return body.height * (0.55 + 0.167 * (np.clip(vel, 2.0, 6.0) - 2.5))


@dataclass(frozen=True)
class Gait:
    """One character's walking style (sampled once per sequence)."""
    step_scale: float       # step length at 1.3 m/s, as a fraction of stature
    cadence_min: float      # steps/s while starting, stopping, turning
    foot_sep: float         # lateral offset of each ankle from the path (m)
    toe_out: float          # rad
    heel_strike: float      # toes-up angle at landing at 1.3 m/s (rad)
    toe_off: float          # heel-up angle at lift-off at 1.3 m/s (rad)
    clearance: float        # swing clearance (m)
    arm_swing: float        # shoulder swing amplitude at 1.3 m/s (rad)
    arm_base: float         # resting shoulder flexion (rad)
    arm_abduct: float
    elbow: float
    lean: float             # forward lean of the spine (rad)
    pelvis_tilt: float
    head_pitch: float
    bob: float              # pelvis vertical bob at 1.3 m/s (m)
    sway: float             # pelvis lateral sway (m)
    pelvis_rot: float       # pelvis yaw oscillation (rad)
    hip_drop: float         # pelvis roll oscillation (rad)
    turn_rate: float        # in-place turning speed (rad/s)
    accel: float            # m/s^2
    decel: float
    lateral: float          # lateral acceleration allowed in turns
    stair_cadence: float    # steps/s on stairs
    step_to: bool           # both feet on each tread


def sample_gait(rng: np.random.Generator, body: Body) -> Gait:
    u = rng.uniform
    return Gait(step_scale=u(0.36, 0.46), cadence_min=u(1.2, 1.6), foot_sep=body.hip_width / 2 * u(0.75, 1.2),
                toe_out=u(0.02, 0.2), heel_strike=u(0.1, 0.3), toe_off=u(0.3, 0.6), clearance=u(0.03, 0.08),
                arm_swing=u(0.12, 0.45), arm_base=u(-0.05, 0.12), arm_abduct=u(0.03, 0.14),
                elbow=u(0.1, 0.45), lean=u(-0.03, 0.12), pelvis_tilt=u(-0.05, 0.12),
                head_pitch=u(-0.05, 0.2), bob=u(0.008, 0.025), sway=u(0.01, 0.03), pelvis_rot=u(0.06, 0.16),
                hip_drop=u(0.0, 0.06), turn_rate=u(2.0, 3.2), accel=u(1.0, 1.8), decel=u(1.0, 1.8),
                lateral=u(1.2, 2.2), stair_cadence=u(1.6, 2.2), step_to=bool(rng.random() < 0.08))


@dataclass
class Stance:
    """Where a behaviour leaves the body: standing (or seated) with both feet planted."""
    pelvis: np.ndarray          # [3]
    yaw: float
    level: int
    feet: list                  # [left Plant, right Plant], their lift frames still open (NEVER)
    exit: np.ndarray | None = None   # free spot to leave from (when standing inside the margin)


@dataclass
class Segment:
    """Per-frame tracks of one behaviour, local frame times 0..n-1."""
    n: int
    pelvis: np.ndarray          # [n, 3]
    yaw: np.ndarray             # [n]
    channels: dict              # upper-body control name -> [n, ...]
    amps: dict                  # oscillation amplitudes: swing, rot, sway, bob, roll -> [n]
    tag: np.ndarray             # [n] behaviour index
    lifts: dict                 # side -> local frame the current plant lifts
    plants: list                # new Plants (local times)
    seat: np.ndarray | None = None      # [n] bool: pelvis on the seat
    seat_point: np.ndarray | None = None  # [3]
    final_turn: int = 0                 # walks: first frame of the closing turn (n when none)
    hands: np.ndarray | None = None     # [n, 2] bool: wrist on its surface
    hand_points: np.ndarray | None = None  # [2, 3]


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def foot_target(body: Body, side: int, ankle_xy, yaw, ground) -> np.ndarray:
    """The toe (foot joint) position [3] of a flat foot whose ankle is over ankle_xy."""
    v = body.ankle_to_foot[side]
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array((ankle_xy[0] + c * v[0] - s * v[1], ankle_xy[1] + s * v[0] + c * v[1],
                     ground + body.foot_height))


def ankle_xy_of(body: Body, plant: Plant) -> np.ndarray:
    v = body.ankle_to_foot[plant.side]
    c, s = np.cos(plant.yaw), np.sin(plant.yaw)
    return plant.toe[:2] - np.array((c * v[0] - s * v[1], s * v[0] + c * v[1]))


def foot_extent(body, side):
    """(heel behind ankle, toe tip ahead of ankle) along the foot (m)."""
    return -body.heel[side, 0], body.ankle_to_foot[side, 0] + body.toe_tip[side, 0]
