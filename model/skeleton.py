"""Model skeletons: joint names, parents, root, left/right pairs, and the pose representation.

The default skeleton is the 22 SMPL-X body joints (root = pelvis, index 0). GTA-IM's 21-joint
"minimal skeleton" (root = spine4, index 14) is supported for models trained on GTA-IM.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Skeleton:
    name: str
    joints: tuple[str, ...]
    parents: tuple[int, ...]          # -1 for the root
    root: int

    @property
    def num_joints(self) -> int:
        return len(self.joints)

    def index(self, joint: str) -> int:
        return self.joints.index(joint)

    @property
    def left_right_pairs(self) -> tuple[tuple[int, int], ...]:
        """(left, right) joint index pairs, matched by name."""
        pairs = []
        for i, name in enumerate(self.joints):
            if name.startswith("left_"):
                pairs.append((i, self.joints.index("right_" + name[5:])))
        return tuple(pairs)

    @property
    def mirror_order(self) -> np.ndarray:
        """Joint indices [J] with every left joint and its right one swapped."""
        order = np.arange(self.num_joints)
        for a, b in self.left_right_pairs:
            order[a], order[b] = b, a
        return order

    @property
    def bones(self) -> tuple[tuple[int, int], ...]:
        """(parent, child) pairs for every non-root joint."""
        return tuple((p, c) for c, p in enumerate(self.parents) if p >= 0)

    def check(self, joints_shape: tuple[int, ...], what: str) -> None:
        """Raise a clear ValueError unless the array is [..., J, 3] for this skeleton."""
        if len(joints_shape) < 2 or joints_shape[-1] != 3 or joints_shape[-2] != self.num_joints:
            raise ValueError(
                f"{what} has shape {tuple(joints_shape)}, but the {self.name} skeleton needs "
                f"[..., {self.num_joints}, 3] joint positions")


SMPLX22 = Skeleton(
    name="smplx22",
    joints=("pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
            "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
            "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
            "left_elbow", "right_elbow", "left_wrist", "right_wrist"),
    parents=(-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19),
    root=0,
)

# Order and bones from GTA-IM's LIMBS (docs/method.md §2); the tree is re-rooted at spine4.
GTAIM21 = Skeleton(
    name="gtaim21",
    joints=("head", "neck", "right_clavicle", "right_shoulder", "right_elbow", "right_wrist",
            "left_clavicle", "left_shoulder", "left_elbow", "left_wrist", "spine0", "spine1",
            "spine2", "spine3", "spine4", "right_hip", "right_knee", "right_ankle", "left_hip",
            "left_knee", "left_ankle"),
    parents=(1, 10, 1, 2, 3, 4, 1, 6, 7, 8, 11, 12, 13, 14, -1, 14, 15, 16, 14, 18, 19),
    root=14,
)

SKELETONS = {s.name: s for s in (SMPLX22, GTAIM21)}


def get_skeleton(name: str) -> Skeleton:
    try:
        return SKELETONS[name]
    except KeyError:
        raise ValueError(f"unknown skeleton {name!r}; known: {', '.join(SKELETONS)}") from None


def to_model_pose(joints, root: int):
    """The representation both networks read (docs/method.md §2).

    joints: [..., F, J, 3] positions (metres). Returns [..., F, J*3]: the root slot keeps the
    global root position, every other joint is relative to the root of the same frame.
    Works on numpy arrays and torch tensors (this module itself needs no torch).
    """
    rel = joints - joints[..., root:root + 1, :]      # a new array or tensor, safe to write
    rel[..., root, :] = joints[..., root, :]
    return rel.reshape(*joints.shape[:-2], joints.shape[-2] * 3)


def from_model_pose(pose, root: int):
    """Inverse of `to_model_pose`: [..., F, J*3] → global joints [..., F, J, 3]."""
    j = pose.reshape(*pose.shape[:-1], pose.shape[-1] // 3, 3)
    out = j + j[..., root:root + 1, :]
    out[..., root, :] = j[..., root, :]
    return out


def mirror_joints(joints: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """[..., J, 3] reflected in the x-z plane with left and right swapped: a body, mirrored."""
    joints = np.asarray(joints)
    return joints[..., skeleton.mirror_order, :] * np.array((1.0, -1.0, 1.0), dtype=joints.dtype)


def mirror_contacts(contacts: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """Contact points [..., J, 4] (xyz, flag) of a body mirrored by `mirror_joints`: each follows its joint."""
    out = np.array(np.asarray(contacts)[..., skeleton.mirror_order, :])
    out[..., 1] *= -1
    return out


def bone_lengths(joints: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """joints [..., J, 3] → [..., J-1] lengths of skeleton.bones (metres)."""
    p, c = np.array(skeleton.bones).T
    return np.linalg.norm(joints[..., c, :] - joints[..., p, :], axis=-1)


def _root_outwards(skeleton: Skeleton) -> list[int]:
    """Bone indices (into skeleton.bones) ordered so that every bone comes after its parent's bone."""
    order, placed, bones = [], {skeleton.root}, list(skeleton.bones)
    while len(order) < len(bones):
        for k, (p, c) in enumerate(bones):
            if p in placed and c not in placed:
                order.append(k)
                placed.add(c)
    return order


def with_bone_lengths(joints: np.ndarray, lengths: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """joints [..., J, 3] rebuilt from the root outwards with each bone's direction and the given
    lengths [..., J-1] (of skeleton.bones, broadcast over the leading axes): a forecast keeps the
    character's own proportions. A bone of zero length keeps its parent's position."""
    joints = np.asarray(joints, float)
    out = joints.copy()
    for k in _root_outwards(skeleton):
        p, c = skeleton.bones[k]
        d = joints[..., c, :] - joints[..., p, :]
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        out[..., c, :] = out[..., p, :] + np.where(n > 1e-9, d / np.maximum(n, 1e-9), 0.0) * lengths[..., k, None]
    return out
