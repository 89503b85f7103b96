"""Procedural characters: the rest geometry of one SMPL-X 22-joint body.

A `Body` holds what the pose solver needs: the rest offsets of the rigid (FK) joints, the limb
lengths that two-bone IK keeps exact, and the foot geometry that planted feet rest on.

Body frame: x forward, y left, z up, metres. Side index 0 = left, 1 = right.
Variety (docs/method.md §10): stature 1.5-1.95 m. `sample_captured_body` places joints as captured skeletons
place them: hip width, spine and collar joints, the pelvis above the hips, leg and arm length against
stature, each over a range around the template (`PLACEMENT`), drawn together so that broad hips go with
broad shoulders and long legs with long arms; left and right mirrored, as a rig is. The ranges were read
off the CMU clips' skeletons (tests/model/world/real_body_spread.json). `sample_body`, which the world
still uses, varies the template by +-5 % per segment group and jitters every joint by 2-3 cm.
"""
from __future__ import annotations

import math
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

    def rest_joints(self) -> np.ndarray:
        """[22, 3] the rest pose (every offset as it is: legs straight, arms down), the pelvis over the
        origin and the lower ankle `ankle_height` above the floor z = 0."""
        x = np.zeros_like(self.offsets)
        for j, p in enumerate(SMPLX22.parents[1:], start=1):
            x[j] = x[p] + self.offsets[j]
        x[:, 2] += self.ankle_height - x[ANKLE, 2].min()
        return x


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


# How far a body's joint placement strays from the template's: (low, high) of a factor on the template's
# value, uniform in between. Broad hips go with broad shoulders, long legs with long arms (`_TOGETHER`).
# The CMU skeletons span hip width / leg 0.171-0.224 (the template: 0.166, SMPL-X's narrower hips), the
# pelvis 3 cm below to 10 cm above the hips, collars from at the neck to 9 cm below it, arm / head-joint
# height 0.325-0.379 (tests/model/world/real_body_spread.json); the ranges cover those and the template.
PLACEMENT = {
    "leg": (0.94, 1.07),            # leg length / stature
    "thigh_share": (0.93, 1.07),    # thigh / leg
    "arm": (0.85, 1.12),            # arm length / stature
    "forearm_share": (0.88, 1.04),  # forearm / arm
    "hips": (0.96, 1.40),           # hip width / leg length
    "shoulders": (0.80, 1.15),      # shoulder width / stature
    "collar_out": (0.35, 1.25),     # collar's share of the shoulder half-width
    "collar_drop": (0.30, 1.20),    # collar below the neck
    "shoulder_drop": (0.75, 1.25),  # shoulder below the neck
    "pelvis_up": (-0.45, 1.45),     # pelvis above the hips (negative: below them, as some rigs have it)
    "head": (0.80, 1.20),           # neck to head joint
    "spine1": (0.64, 1.36),         # spine1..3: their place on the pelvis-neck chain (share of its height)
    "spine2": (0.82, 1.14),
    "spine3": (0.97, 1.23),
}
_TOGETHER = {("hips", "shoulders"): 0.5, ("leg", "arm"): 0.4}
_T = _TEMPLATE
_LEG = -_T["left_knee"][2] - _T["left_ankle"][2]                      # 0.785 m
_ARM = -_T["left_elbow"][2] - _T["left_wrist"][2]                     # 0.54 m
_SHOULDER_Y = _T["left_collar"][1] + _T["left_shoulder"][1]           # shoulder half-width 0.175 m
_NECK_Z = sum(_T[n][2] for n in ("spine1", "spine2", "spine3", "neck"))   # pelvis to neck, 0.50 m
_SPINE_SHARE = np.cumsum([_T[n][2] for n in ("spine1", "spine2", "spine3")]) / _NECK_Z


def _placement(rng: np.random.Generator) -> dict[str, float]:
    """One draw of every `PLACEMENT` factor: uniform marginals, correlated through a Gaussian copula."""
    names = list(PLACEMENT)
    corr = np.eye(len(names))
    for (a, b), r in _TOGETHER.items():
        corr[names.index(a), names.index(b)] = corr[names.index(b), names.index(a)] = r
    z = np.linalg.cholesky(corr) @ rng.normal(size=len(names))
    u = [0.5 * (1 + math.erf(v / math.sqrt(2))) for v in z]
    return {n: lo + (hi - lo) * q for n, q, (lo, hi) in zip(names, u, PLACEMENT.values())}


def _feet(rng: np.random.Generator, height: float) -> tuple[float, float, np.ndarray]:
    """(ankle height, foot joint height, [3] foot joint minus ankle of the left foot). Rigs differ most
    here, but a planted foot keeps its joints off the floor."""
    ankle_height = float(rng.uniform(0.065, 0.10)) * height / _TEMPLATE_HEIGHT
    foot_height = float(rng.uniform(0.018, 0.042))
    fwd = float(rng.uniform(0.105, 0.15)) * height / _TEMPLATE_HEIGHT
    lat = float(rng.uniform(0.0, 0.015))
    return ankle_height, foot_height, np.array([fwd, lat, foot_height - ankle_height])


def _mirror_right(off: np.ndarray, rng: np.random.Generator) -> None:
    """The right side's offsets: the left's mirrored, plus a touch of asymmetry (1 % of the offset, as
    captured skeletons differ left to right)."""
    for j, name in enumerate(SMPLX22.joints):
        if name.startswith("left_") and not name.endswith("_foot"):
            off[J("right_" + name[5:])] = off[j] * (1, -1, 1) + rng.normal(0, 0.01 * np.linalg.norm(off[j]), 3)
    off[FOOT[1]] = off[FOOT[0]] * (1, -1, 1)


def _body(off: np.ndarray, height: float, ankle_height: float, foot_height: float) -> Body:
    k = height / _TEMPLATE_HEIGHT
    return Body(height=height, offsets=off, thigh=np.linalg.norm(off[KNEE], axis=1),
                shin=np.linalg.norm(off[ANKLE], axis=1), upper_arm=np.linalg.norm(off[ELBOW], axis=1),
                forearm=np.linalg.norm(off[WRIST], axis=1), ankle_height=ankle_height, foot_height=foot_height,
                heel=np.array([[-_HEEL_BACK * k, 0.0, -ankle_height]] * 2),
                toe_tip=np.array([[_TOE_TIP * k, 0.0, -foot_height]] * 2))


def template_body(height: float = _TEMPLATE_HEIGHT) -> Body:
    """The template itself, scaled to `height`, feet in the middle of their ranges: the body every
    `PLACEMENT` factor is relative to."""
    k = height / _TEMPLATE_HEIGHT
    off = _template() * k
    ankle_height, foot_height = 0.0825 * k, 0.03
    off[FOOT] = (0.1275 * k, 0.0075, foot_height - ankle_height) * np.array([[1, 1, 1], [1, -1, 1]])
    return _body(off, height, ankle_height, foot_height)


def sample_captured_body(rng: np.random.Generator, height: float | None = None) -> Body:
    """A random body placed as captured skeletons are: stature in [1.5, 1.95] m unless given, joints as
    `PLACEMENT` draws them.
    The spine takes up what legs, pelvis, neck and head leave, so the stature is exact."""
    if height is None:
        height = float(rng.uniform(1.5, 1.95))
    k = height / _TEMPLATE_HEIGHT
    f = _placement(rng)
    ankle_height, foot_height, foot = _feet(rng, height)
    sagittal = rng.normal(0, 0.008 * k, 8)             # joints a little ahead of or behind their parent
    off = np.zeros((SMPLX22.num_joints, 3))

    def down(x: float, length: float) -> tuple[float, float, float]:
        """An offset of this length hanging straight down but `x` forward (a limb bone)."""
        x = float(np.clip(x, -0.3 * length, 0.3 * length))
        return x, 0.0, -math.sqrt(length * length - x * x)

    leg = f["leg"] * _LEG * k
    thigh = f["thigh_share"] * _T["left_knee"][2] / -_LEG * leg
    off[KNEE[0]], off[ANKLE[0]] = down(sagittal[0], thigh), down(-sagittal[0], leg - thigh)
    pelvis_up = f["pelvis_up"] * -_T["left_hip"][2] * k
    off[HIP[0]] = (sagittal[1], f["hips"] * _T["left_hip"][1] / _LEG * leg, -pelvis_up)
    arm = f["arm"] * _ARM * k
    forearm = f["forearm_share"] * _T["left_wrist"][2] / -_ARM * arm
    off[ELBOW[0]], off[WRIST[0]] = down(sagittal[2], arm - forearm), down(sagittal[3], forearm)
    off[FOOT[0]] = foot

    head = f["head"] * k * np.array(_T["head"])
    neck_z = (height - _HEAD_TOP * k - head[2] - ankle_height - STANDING_EXTENSION * leg - pelvis_up)
    spine_z = np.array([f["spine1"], f["spine2"], f["spine3"]]) * _SPINE_SHARE * neck_z
    spine_x = np.array([_T[n][0] for n in ("spine1", "spine2", "spine3", "neck")]) * k + sagittal[4:8]
    off[[SPINE1, SPINE2, SPINE3, NECK], 0] = spine_x
    off[[SPINE1, SPINE2, SPINE3, NECK], 2] = np.diff(np.r_[0.0, spine_z, neck_z])
    off[HEAD] = head
    # Collar and shoulder placed against the neck (where rigs agree most), then written from spine3.
    half = f["shoulders"] * _SHOULDER_Y * k
    collar_y = f["collar_out"] * _T["left_collar"][1] / _SHOULDER_Y * half
    neck_above_spine3 = off[NECK, 2]
    collar_z = neck_above_spine3 - f["collar_drop"] * (_T["neck"][2] - _T["left_collar"][2]) * k
    shoulder_z = neck_above_spine3 - f["shoulder_drop"] * (
        _T["neck"][2] - _T["left_collar"][2] - _T["left_shoulder"][2]) * k
    off[COLLAR[0]] = (_T["left_collar"][0] * k, collar_y, collar_z)
    off[SHOULDER[0]] = (_T["left_shoulder"][0] * k, half - collar_y, shoulder_z - collar_z)
    _mirror_right(off, rng)
    return _body(off, height, ankle_height, foot_height)


def sample_body(rng: np.random.Generator, height: float | None = None) -> Body:
    """The bodies of the synthetic world today and the demo's character: the template at +-5 % per segment
    group, every joint jittered by 2-3 cm, rescaled to the stature. Hip width can leave the human range
    here; `sample_captured_body` replaces it once sitting works as often with its bodies."""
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
    # Mirrored left/right; midline joints move only in the sagittal plane.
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
    ankle_height, foot_height, foot = _feet(rng, height)
    off[FOOT[0]], off[FOOT[1]] = foot, foot * (1, -1, 1)
    # Rescale so the stature is exactly the sampled height; feet heights keep their absolute range.
    s = (height - ankle_height - _HEAD_TOP * height / _TEMPLATE_HEIGHT) / (_stature(off, 0.0) - _HEAD_TOP)
    off[np.setdiff1d(np.arange(len(off)), FOOT)] *= s
    return _body(off, height, ankle_height, foot_height)
