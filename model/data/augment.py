"""Body augmentation for training items: mirrored, scaled and re-proportioned characters.

Real shots are of other people than the training clips: taller and shorter, wider hips, longer arms,
moving to the left where a clip moved to the right. Each training item draws (reproducibly, from the
item's generator) one `BodyChange` and applies it in the window frame (origin at the root of the last
observed frame, before the yaw turn) to its joints, its contact points and its scene points alike:

mirror   with chance `mirror`, y -> -y and every left joint swapped with its right one (the contact
         points follow their joints), a clip of a left turn becomes one of a right turn
scale    the whole window (body, scene, contacts) by a factor drawn in `scale`: a taller or shorter
         person in a proportionally larger or smaller room
jitter   the upper body's bones (spine, neck, head, collars, arms) each lengthened or shortened by a
         factor drawn around 1 (sd `jitter`, within +-2.5 sd) over the whole window, directions kept;
         the hips moved apart or together along the pelvis's side axis by up to `hip_width` of their
         distance. The legs keep their lengths, so a foot on the floor stays on it.

Playback speed is a data-level change (`time_scaled`): locomotion sequences resampled in time.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..skeleton import Skeleton, bone_lengths, mirror_contacts, mirror_joints, with_bone_lengths
from .sequence_io import MotionSequence

UPPER = ("spine", "neck", "head", "collar", "clavicle", "shoulder", "elbow", "wrist")
LEG = ("hip", "knee", "ankle", "foot")


@dataclass(frozen=True)
class Augment:
    """How much each change may vary (a zero turns it off)."""
    mirror: float = 0.5                   # chance of a mirrored window
    scale: tuple[float, float] = (0.87, 1.15)
    jitter: float = 0.06                  # sd of each upper-body bone's length factor
    hip_width: float = 0.15               # the hips' distance changes by up to this fraction

    @classmethod
    def off(cls) -> "Augment":
        return cls(mirror=0.0, scale=(1.0, 1.0), jitter=0.0, hip_width=0.0)

    def draw(self, rng: np.random.Generator, skeleton: Skeleton) -> "BodyChange":
        nb = skeleton.num_joints - 1
        factor = np.ones(nb)
        if self.jitter > 0:
            upper = np.array([any(k in skeleton.joints[c] for k in UPPER) for _, c in skeleton.bones])
            factor[upper] = 1 + np.clip(rng.normal(0, self.jitter, upper.sum()), -2.5 * self.jitter, 2.5 * self.jitter)
        return BodyChange(mirror=bool(rng.random() < self.mirror), scale=float(rng.uniform(*self.scale)),
                          bone_factor=factor, hip_width=float(rng.uniform(-self.hip_width, self.hip_width)))


@dataclass(frozen=True)
class BodyChange:
    mirror: bool
    scale: float
    bone_factor: np.ndarray               # [J-1] per bone of skeleton.bones
    hip_width: float                      # relative change of the hips' distance

    def joints(self, joints: np.ndarray, skeleton: Skeleton) -> np.ndarray:
        """joints [F, J, 3] (window frame) changed."""
        out = np.asarray(joints, float)
        if np.any(self.bone_factor != 1):
            out = with_bone_lengths(out, bone_lengths(out, skeleton) * self.bone_factor, skeleton)
        if self.hip_width:
            out = _spread_legs(out, skeleton, self.hip_width)
        if self.mirror:
            out = mirror_joints(out, skeleton)
        return out * self.scale

    def points(self, points: np.ndarray) -> np.ndarray:
        """Scene points [N, 3] (window frame) changed."""
        out = np.asarray(points, float) * self.scale
        if self.mirror:
            out = out * (1.0, -1.0, 1.0)
        return out

    def contacts(self, contacts: np.ndarray, skeleton: Skeleton) -> np.ndarray:
        """Contact points [T, J, 4] (xyz, flag; window frame) changed: each follows its joint."""
        out = np.array(contacts, float)
        if self.mirror:
            out = mirror_contacts(out, skeleton)
        out[..., :3] = np.where(out[..., 3:] > 0.5, out[..., :3] * self.scale, 0.0)
        return out


def _leg_chain(skeleton: Skeleton, hip: int) -> list[int]:
    out, frontier = [hip], [hip]
    while frontier:
        frontier = [c for c, p in enumerate(skeleton.parents) if p in frontier]
        out += frontier
    return out


def _spread_legs(joints: np.ndarray, skeleton: Skeleton, change: float) -> np.ndarray:
    """Move each leg (hip and everything below it) along the left-right hip line, horizontally, so that
    the hips' distance changes by the fraction `change`."""
    try:
        left, right = skeleton.index("left_hip"), skeleton.index("right_hip")
    except ValueError:
        return joints
    side = joints[:, left] - joints[:, right]
    side[:, 2] = 0.0
    half = 0.5 * change * np.linalg.norm(side, axis=-1, keepdims=True)
    unit = side / np.maximum(np.linalg.norm(side, axis=-1, keepdims=True), 1e-9)
    out = joints.copy()
    out[:, _leg_chain(skeleton, left)] += (half * unit)[:, None]
    out[:, _leg_chain(skeleton, right)] -= (half * unit)[:, None]
    return out


def is_locomotion(seq: MotionSequence, speed: float = 0.5) -> bool:
    """Does the root move faster than `speed` m/s (horizontally) over at least half of the frames?"""
    root = np.asarray(seq.joints[:, 0, :2], float)
    if len(root) < 3:
        return False
    v = np.linalg.norm(np.gradient(root, axis=0), axis=-1) * seq.fps
    return bool(np.median(v) > speed)


def time_scaled(seq: MotionSequence, rate: float) -> MotionSequence:
    """The sequence played `rate` times as fast (frames interpolated, at the same frame rate): labels,
    contacts and behaviours from the nearest source frame. Named `<name>_x<rate>`."""
    if rate <= 0:
        raise ValueError(f"the playback rate must be positive, not {rate}")
    src = np.arange(0.0, seq.frames - 1 + 1e-9, rate)
    i0 = np.minimum(np.floor(src).astype(int), seq.frames - 1)
    i1 = np.minimum(i0 + 1, seq.frames - 1)
    w = (src - i0)[:, None, None]
    joints = ((1 - w) * seq.joints[i0] + w * seq.joints[i1]).astype(seq.joints.dtype)
    near = np.minimum(np.rint(src).astype(int), seq.frames - 1)
    return replace(seq, joints=joints, name=f"{seq.name}_x{rate:g}",
                   contact_joint_point=None if seq.contact_joint_point is None else seq.contact_joint_point[near],
                   behaviour=None if seq.behaviour is None else seq.behaviour[near])


def with_time_scaled(sequences: list[MotionSequence], rates) -> list[MotionSequence]:
    """The sequences and, for each locomotion sequence (`is_locomotion`), a copy at every rate."""
    return list(sequences) + [time_scaled(s, r) for s in sequences if is_locomotion(s) for r in rates]
