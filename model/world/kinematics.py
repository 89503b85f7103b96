"""From per-frame controls to the 22 joint positions: forward kinematics plus analytic two-bone IK.

Every joint is its parent plus a rotated rest offset (rigid), or the knee/elbow of a two-bone IK
chain whose two lengths are exact, so bone lengths never vary. Blends happen on the controls; the
pose is always solved afterwards, which is why blending never stretches a bone.

World frame: Z up, metres. Angles in radians. Yaw about +z (0 = facing +x); pitch about the body's
left axis (+ tips the forward axis down: a forward lean, or a heel lifted off the floor); roll
about the forward axis (+ lifts the left side).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .character import (
    ANKLE,
    COLLAR,
    ELBOW,
    FOOT,
    HEAD,
    HIP,
    KNEE,
    NECK,
    PELVIS,
    SHOULDER,
    SIDE_SIGN,
    SPINE1,
    SPINE2,
    SPINE3,
    WRIST,
    Body,
)

ARM_MODES = ("world", "pelvis", "chest", "thigh")
MIRROR = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, 1.0]])      # left-side offsets -> (left, right)
# Elbow hints in the chest frame for each way of placing a hand (left side; y mirrors): elbows go
# down and back when reaching, out when the hands rest on the hips, down when crossing the arms.
_POLES = {"world": (-0.15, 0.5, -0.85), "pelvis": (-0.4, 1.0, -0.3), "chest": (0.2, 0.7, -0.8),
          "thigh": (-0.3, 0.5, -0.8)}


def rot_x(a):
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def rot_y(a):
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rot_z(a):
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def rot_zyx(yaw, pitch, roll):
    """[..., 3, 3] = Rz(yaw) Ry(pitch) Rx(roll)."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def apply(r, v):
    """Rotate vectors: r [..., 3, 3], v [..., 3] (broadcast) -> [..., 3]."""
    return np.einsum("...ij,...j->...i", r, v)


def two_bone_joint_positions(root, target, pole, l1, l2, max_extension=0.998):
    """Analytic two-bone IK.

    root, target, pole: [..., 3] (pole = direction the middle joint should bend towards);
    l1, l2: bone lengths (broadcast). Returns (middle [..., 3], end [..., 3]); `end` equals the
    target unless it is out of reach, in which case it lies on the root-target line at full reach.
    Both bone lengths are exact in every case.
    """
    l1 = np.asarray(l1, float)[..., None]
    l2 = np.asarray(l2, float)[..., None]
    v = target - root
    d = np.linalg.norm(v, axis=-1, keepdims=True)
    n = v / np.maximum(d, 1e-9)
    d = np.clip(d, np.abs(l1 - l2) + 1e-4, (l1 + l2) * max_extension)
    a = (l1 * l1 - l2 * l2 + d * d) / (2 * d)
    h = np.sqrt(np.maximum(l1 * l1 - a * a, 0.0))
    m = pole - np.sum(pole * n, -1, keepdims=True) * n
    mn = np.linalg.norm(m, axis=-1, keepdims=True)
    # A pole along the limb gives no bend direction; any perpendicular will do (never happens
    # with the hints used here, but must not produce NaNs).
    fallback = np.cross(n, np.array([0.0, 0.0, 1.0]))
    m = np.where(mn > 1e-6, m / np.maximum(mn, 1e-12), fallback / np.maximum(
        np.linalg.norm(fallback, axis=-1, keepdims=True), 1e-9))
    return root + a * n + h * m, root + d * n


def _empty(f, *shape):
    return np.zeros((f, *shape))


@dataclass
class Controls:
    """Per-frame body controls for F frames (world frame, metres, radians)."""
    pelvis: np.ndarray                 # [F, 3] pelvis joint position
    yaw: np.ndarray                    # [F] pelvis heading
    pitch: np.ndarray                  # [F] pelvis forward tilt
    roll: np.ndarray                   # [F]
    spine_pitch: np.ndarray            # [F] total lean of spine1..spine3 relative to the pelvis
    spine_roll: np.ndarray             # [F]
    spine_twist: np.ndarray            # [F] chest yaw relative to the pelvis
    head_yaw: np.ndarray               # [F] head relative to the chest
    head_pitch: np.ndarray             # [F]
    toe: np.ndarray                    # [F, 2, 3] foot joint positions (left, right)
    foot_yaw: np.ndarray               # [F, 2]
    foot_pitch: np.ndarray             # [F, 2] + = heel up (rotation about the foot joint)
    arm_flex: np.ndarray               # [F, 2] shoulder flexion (+ = arm forward)
    arm_abduct: np.ndarray             # [F, 2] (+ = arm away from the body)
    elbow_flex: np.ndarray             # [F, 2]
    # Hand placement: per mode a target [F, 2, 3] and a weight [F, 2]; what weight is left over
    # goes to the FK swing above. world: world position; pelvis/chest: offset in that frame from
    # the pelvis/spine3 joint; thigh: (fraction hip->knee, up, outward) on the thigh.
    arm_target: dict = field(default_factory=dict)
    arm_weight: dict = field(default_factory=dict)
    # Applied after the blend: a world wrist target that wins by its weight (collision fixes).
    hand_override: np.ndarray | None = None          # [F, 2, 3]
    hand_override_weight: np.ndarray | None = None   # [F, 2]

    @classmethod
    def zeros(cls, f: int) -> "Controls":
        c = cls(*(_empty(f, 3) if k == "pelvis" else _empty(f) for k in (
            "pelvis", "yaw", "pitch", "roll", "spine_pitch", "spine_roll", "spine_twist",
            "head_yaw", "head_pitch")),
            toe=_empty(f, 2, 3), foot_yaw=_empty(f, 2), foot_pitch=_empty(f, 2),
            arm_flex=_empty(f, 2), arm_abduct=_empty(f, 2), elbow_flex=_empty(f, 2))
        for m in ARM_MODES:
            c.arm_target[m] = _empty(f, 2, 3)
            c.arm_weight[m] = _empty(f, 2)
        return c

    @property
    def frames(self) -> int:
        return len(self.yaw)

    def arrays(self):
        """(name, array) of every per-frame array, arm modes as 'target:mode' / 'weight:mode'."""
        for k, v in vars(self).items():
            if isinstance(v, np.ndarray):
                yield k, v
        for m in ARM_MODES:
            yield "target:" + m, self.arm_target[m]
            yield "weight:" + m, self.arm_weight[m]

    def set(self, name, value):
        if name.startswith("target:"):
            self.arm_target[name[7:]] = value
        elif name.startswith("weight:"):
            self.arm_weight[name[7:]] = value
        else:
            setattr(self, name, value)


def pelvis_frame(c: Controls) -> np.ndarray:
    """[F, 3, 3] pelvis rotation."""
    return rot_zyx(c.yaw, c.pitch, c.roll)


def hip_positions(body: Body, c: Controls) -> np.ndarray:
    """[F, 2, 3] hip joints."""
    return c.pelvis[:, None] + apply(pelvis_frame(c)[:, None], body.offsets[HIP][None])


def foot_frame(yaw, pitch):
    return rot_z(yaw) @ rot_y(pitch)


def ankle_from_toe(body: Body, toe, yaw, pitch):
    """Ankle positions [..., 2, 3] of feet whose foot joint is at `toe` [..., 2, 3]."""
    return toe - apply(foot_frame(yaw, pitch), body.ankle_to_foot)


def solve_pose(body: Body, c: Controls) -> np.ndarray:
    """Joint positions [F, 22, 3] (world, metres) for the controls."""
    f = c.frames
    x = np.zeros((f, 22, 3))
    off = body.offsets
    rp = pelvis_frame(c)
    x[:, PELVIS] = c.pelvis
    x[:, HIP] = c.pelvis[:, None] + apply(rp[:, None], off[HIP][None])
    # The spine bends in three equal-ish parts; the chest is the frame of spine3.
    r, parent = rp, PELVIS
    for j, wj in zip((SPINE1, SPINE2, SPINE3), (0.3, 0.35, 0.35)):
        x[:, j] = x[:, parent] + apply(r, off[j])
        r = r @ rot_zyx(c.spine_twist * wj, c.spine_pitch * wj, c.spine_roll * wj)
        parent = j
    chest = r
    x[:, NECK] = x[:, SPINE3] + apply(chest, off[NECK])
    head_r = chest @ rot_zyx(c.head_yaw, c.head_pitch, 0.0)
    x[:, HEAD] = x[:, NECK] + apply(head_r, off[HEAD])
    x[:, COLLAR] = x[:, SPINE3, None] + apply(chest[:, None], off[COLLAR][None])
    x[:, SHOULDER] = x[:, COLLAR] + apply(chest[:, None], off[SHOULDER][None])

    # Legs: the ankle follows the foot controls; the knee bends towards where the toes point.
    ankle_target = ankle_from_toe(body, c.toe, c.foot_yaw, c.foot_pitch)
    fwd = np.stack([np.cos(c.foot_yaw), np.sin(c.foot_yaw), np.zeros_like(c.foot_yaw)], -1)
    knee, ankle = two_bone_joint_positions(x[:, HIP], ankle_target, fwd, body.thigh[None], body.shin[None])
    x[:, KNEE], x[:, ANKLE] = knee, ankle
    x[:, FOOT] = ankle + apply(foot_frame(c.foot_yaw, c.foot_pitch), body.ankle_to_foot)

    # Arms: FK swing gives a wrist and an elbow direction; hand targets blend in by weight.
    sign = SIDE_SIGN[None, :]
    down = np.array([0.0, 0.0, -1.0])
    upper_r = chest[:, None] @ rot_x(c.arm_abduct * sign) @ rot_y(-c.arm_flex)
    fore_r = chest[:, None] @ rot_x(c.arm_abduct * sign) @ rot_y(-(c.arm_flex + c.elbow_flex))
    elbow_fk = x[:, SHOULDER] + body.upper_arm[None, :, None] * apply(upper_r, down)
    wrist_fk = elbow_fk + body.forearm[None, :, None] * apply(fore_r, down)
    target = wrist_fk.copy()
    pole = elbow_fk - 0.5 * (x[:, SHOULDER] + wrist_fk) + 1e-3 * apply(chest[:, None], (-1, 0, 0))
    pole = pole / np.maximum(np.linalg.norm(pole, axis=-1, keepdims=True), 1e-9)
    total = sum(c.arm_weight[m] for m in ARM_MODES)
    if np.any(total > 0):
        fk_w = np.clip(1.0 - total, 0.0, 1.0)[..., None]
        target = fk_w * wrist_fk
        pole = fk_w * pole
        for m in ARM_MODES:
            wm = c.arm_weight[m][..., None]
            if not np.any(wm):
                continue
            t = c.arm_target[m]
            if m == "world":
                p = t
            elif m == "pelvis":
                p = x[:, PELVIS, None] + apply(rp[:, None], t * MIRROR)
            elif m == "chest":
                p = x[:, SPINE3, None] + apply(chest[:, None], t * MIRROR)
            else:                                  # thigh: along hip->knee, lifted, pushed out
                along = x[:, HIP] + t[..., :1] * (x[:, KNEE] - x[:, HIP])
                out = apply(rp[:, None], MIRROR * (0.0, 1.0, 0.0))
                p = along + t[..., 1:2] * np.array([0, 0, 1.0]) + t[..., 2:3] * out
            target = target + wm * p
            pole = pole + wm * apply(chest[:, None], np.array(_POLES[m]) * MIRROR)
    if c.hand_override is not None:
        w = c.hand_override_weight[..., None]
        target = (1 - w) * target + w * c.hand_override
    elbow, wrist = two_bone_joint_positions(x[:, SHOULDER], target, pole, body.upper_arm[None], body.forearm[None])
    x[:, ELBOW], x[:, WRIST] = elbow, wrist
    return x
