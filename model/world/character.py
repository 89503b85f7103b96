"""Procedural characters: the rest geometry of one SMPL-X 22-joint body.

A `Body` holds what the pose solver needs: the rest offsets of the rigid (FK) joints, the limb
lengths that two-bone IK keeps exact, and the foot geometry that planted feet rest on.

Body frame: x forward, y left, z up, metres. Side index 0 = left, 1 = right.
Variety (docs/method.md §10): stature 1.5-1.95 m, +-5 % per segment group, every joint placement jittered by
2-3 cm (mirrored left/right, as a rig would be), then rescaled so the stature is exact.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..skeleton import SMPLX22

J = SMPLX22.index
PELVIS, SPINE1, SPINE2, SPINE3, NECK, HEAD = (J(n) for n in
                                              ("pelvis", "spine1", "spine2", "spine3", "neck", "head"))
HIP = np.array([J("left_hip"), J("right_hip")])
KNEE = np.array([J("left_knee"), J("right_knee")])
ANKLE = np.array([J("left_ankle"), J("right_ankle")])
FOOT = np.array([J("left_foot"), J("right_foot")])
COLLAR = np.array([J("left_collar"), J("right_collar")])
SHOULDER = np.array([J("left_shoulder"), J("right_shoulder")])
ELBOW = np.array([J("left_elbow"), J("right_elbow")])
WRIST = np.array([J("left_wrist"), J("right_wrist")])
SIDE_SIGN = np.array([1.0, -1.0])          # +y is the body's left

# Template for a 1.70 m body, offsets from the parent joint in the body frame (left side; the right
# side mirrors y). Values follow the SMPL-X neutral body's joint layout, rounded.
_TEMPLATE_HEIGHT = 1.70
_TEMPLATE = {
    "left_hip": (0.0, 0.065, -0.09), "spine1": (-0.01, 0.0, 0.11),
    "left_knee": (0.0, 0.0, -0.385), "spine2": (0.01, 0.0, 0.135),
    "left_ankle": (0.0, 0.0, -0.40), "spine3": (0.0, 0.0, 0.055),
    "left_foot": (0.125, 0.01, -0.055), "neck": (-0.015, 0.0, 0.20),
    "left_collar": (-0.01, 0.075, 0.11), "head": (0.04, 0.0, 0.09),
    "left_shoulder": (-0.01, 0.10, 0.02), "left_elbow": (0.0, 0.0, -0.28),
    "left_wrist": (0.0, 0.0, -0.26),
}
_HEAD_TOP = 0.145           # crown above the head joint
_HEEL_BACK = 0.055          # heel behind the ankle
_TOE_TIP = 0.06             # toe tip ahead of the foot joint
STANDING_EXTENSION = 0.99   # hip-ankle distance / leg length when standing at rest


@dataclass(frozen=True)
class Body:
    """One character's rest geometry (metres, body frame x fwd / y left / z up)."""
    height: float                 # stature, sole to crown
    offsets: np.ndarray           # [22, 3] joint minus parent joint at rest; row 0 unused
    thigh: np.ndarray             # [2] hip-knee lengths (left, right)
    shin: np.ndarray              # [2] knee-ankle lengths
    upper_arm: np.ndarray         # [2] shoulder-elbow lengths
    forearm: np.ndarray           # [2] elbow-wrist lengths
    ankle_height: float           # ankle above the sole, foot flat
    foot_height: float            # foot joint above the sole, foot flat
    heel: np.ndarray              # [2, 3] heel point on the sole minus the ankle, foot frame
    toe_tip: np.ndarray           # [2, 3] toe tip on the sole minus the foot joint, foot frame

    @property
    def ankle_to_foot(self) -> np.ndarray:
        """[2, 3] foot joint minus ankle, foot frame (flat foot)."""
        return self.offsets[FOOT]

    @property
    def leg_length(self) -> np.ndarray:
        return self.thigh + self.shin

    @property
    def arm_length(self) -> np.ndarray:
        return self.upper_arm + self.forearm

    @property
    def hip_below_pelvis(self) -> float:
        return float(-self.offsets[HIP, 2].mean())

    @property
    def pelvis_height(self) -> float:
        """Standing pelvis height above the floor, feet flat, legs at STANDING_EXTENSION."""
        return float(self.ankle_height + STANDING_EXTENSION * self.leg_length.min()
                     + self.hip_below_pelvis)

    @property
    def hip_width(self) -> float:
        return float(self.offsets[HIP[0], 1] - self.offsets[HIP[1], 1])


def _stature(offsets: np.ndarray, ankle_height: float) -> float:
    leg = np.linalg.norm(offsets[KNEE[0]]) + np.linalg.norm(offsets[ANKLE[0]])
    up = sum(offsets[j, 2] for j in (SPINE1, SPINE2, SPINE3, NECK, HEAD))
    return ankle_height + STANDING_EXTENSION * leg - offsets[HIP[0], 2] + up + _HEAD_TOP


def _template() -> np.ndarray:
    off = np.zeros((SMPLX22.num_joints, 3))
    for name, v in _TEMPLATE.items():
        off[J(name)] = v
        if name.startswith("left_"):
            off[J("right_" + name[5:])] = (v[0], -v[1], v[2])
    return off


def sample_body(rng: np.random.Generator, height: float | None = None) -> Body:
    """A random body: stature in [1.5, 1.95] m unless given, varied proportions and joint placement."""
    if height is None:
        height = float(rng.uniform(1.5, 1.95))
    off = _template()
    legs, torso, arms, neck, shoulders, hips = rng.uniform(0.95, 1.05, 6)     # +-5 % per group
    off[np.r_[KNEE, ANKLE]] *= legs
    off[[SPINE1, SPINE2, SPINE3]] *= torso
    off[[NECK, HEAD]] *= neck
    off[np.r_[ELBOW, WRIST]] *= arms
    off[np.r_[COLLAR, SHOULDER], 1] *= shoulders
    off[HIP, 1] *= hips

    # Joint placement jitter: a rig puts joints 2-3 cm from where another rig would. Mirrored so the
    # body stays (nearly) symmetric; midline joints move only in the sagittal plane.
    left = [j for j, n in enumerate(SMPLX22.joints) if n.startswith("left_")]
    mid = [j for j, n in enumerate(SMPLX22.joints) if j > 0 and not n.startswith(("left_", "right_"))]
    def jitter(n, planar):
        d = rng.normal(size=(n, 3))
        if planar:
            d[:, 1] = 0.0
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return d * rng.uniform(0.015, 0.03, size=(n, 1))
    jl = jitter(len(left), False)
    for k, j in enumerate(left):
        if SMPLX22.joints[j].endswith(("_foot", "_ankle")):
            continue                                               # feet are set below
        r = SMPLX22.index("right_" + SMPLX22.joints[j][5:])
        off[j] += jl[k]
        off[r] += jl[k] * (1, -1, 1) + rng.normal(0, 0.002, 3)     # a touch of asymmetry
    off[mid] += jitter(len(mid), True)
    # Keep every limb offset pointing the way its bone runs (jitter must not fold a limb).
    off[np.r_[KNEE, ANKLE, ELBOW, WRIST], 2] = -np.abs(off[np.r_[KNEE, ANKLE, ELBOW, WRIST], 2])
    # Feet: rigs differ most here, but a planted foot keeps its joints off the floor.
    ankle_height = float(rng.uniform(0.065, 0.10)) * height / _TEMPLATE_HEIGHT
    foot_height = float(rng.uniform(0.018, 0.042))
    fwd = float(rng.uniform(0.105, 0.15)) * height / _TEMPLATE_HEIGHT
    lat = float(rng.uniform(0.0, 0.015))
    off[FOOT[0]] = (fwd, lat, foot_height - ankle_height)
    off[FOOT[1]] = (fwd, -lat, foot_height - ankle_height)

    # Rescale so the stature is exactly the sampled height; feet heights keep their absolute range.
    s = (height - ankle_height - _HEAD_TOP * height / _TEMPLATE_HEIGHT) / (
        _stature(off, 0.0) - _HEAD_TOP)
    foot = off[FOOT].copy()
    off *= s
    off[FOOT] = foot
    thigh = np.linalg.norm(off[KNEE], axis=1)
    shin = np.linalg.norm(off[ANKLE], axis=1)
    k = height / _TEMPLATE_HEIGHT
    heel = np.array([[-_HEEL_BACK * k, 0.0, -ankle_height]] * 2)
    toe_tip = np.array([[_TOE_TIP * k, 0.0, -foot_height]] * 2)
    return Body(height=height, offsets=off, thigh=thigh, shin=shin,
                upper_arm=np.linalg.norm(off[ELBOW], axis=1),
                forearm=np.linalg.norm(off[WRIST], axis=1), ankle_height=ankle_height,
                foot_height=foot_height, heel=heel, toe_tip=toe_tip)
