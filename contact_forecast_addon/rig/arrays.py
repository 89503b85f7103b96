"""A rig's rest state as arrays (numpy only): bone names, parents, rest matrices, connections, and the
tails of its leaf bones as bones of their own (capture skeletons end a foot at its tail: no toe bone)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class RigArrays:
    """The rig's rest state: bone names, parents (-1: none), rest matrices [B, 4, 4] (armature space),
    and which bones are connected to their parent (cannot be translated). Bones from index `real` on
    are tails: "<leaf>_end", a leaf bone's tail, posed with it (read, never keyed)."""
    names: list
    parents: np.ndarray
    rest: np.ndarray
    connected: np.ndarray
    real: int = -1              # how many bones the armature has (-1: all of them)

    @property
    def real_count(self) -> int:
        return len(self.names) if self.real < 0 else self.real

    def extend_pose(self, pose: np.ndarray) -> np.ndarray:
        """Pose matrices of the armature's bones [..., real, 4, 4] → with the tails [..., B, 4, 4]."""
        n = self.real_count
        if n == len(self.names):
            return pose
        parents = self.parents[n:]
        offsets = np.linalg.solve(self.rest[parents], self.rest[n:])        # rest[parent]⁻¹ @ rest[tail]
        return np.concatenate([pose, pose[..., parents, :, :] @ offsets], axis=-3)

    def extend_basis(self, basis: np.ndarray) -> np.ndarray:
        """Local matrices [..., real, 4, 4] → with the tails' (identity) [..., B, 4, 4]."""
        extra = len(self.names) - self.real_count
        if not extra:
            return basis
        eye = np.broadcast_to(np.eye(4), basis.shape[:-3] + (extra, 4, 4))
        return np.concatenate([basis, eye], axis=-3)

    @classmethod
    def from_heads(cls, names, parents, heads) -> "RigArrays":
        """A rig known only by its bone heads [B, 3] (rest matrices are translations; nothing connected)."""
        heads = np.asarray(heads, np.float64)
        rest = np.tile(np.eye(4), (len(names), 1, 1))
        rest[:, :3, 3] = heads
        return cls(list(names), np.asarray(parents, int), rest, np.zeros(len(names), bool))

    @property
    def heads(self) -> np.ndarray:
        """Rest heads [B, 3], armature space."""
        return self.rest[:, :3, 3]

    def index(self, name: str) -> int:
        return self.names.index(name)

    def ancestors(self, b: int) -> list[int]:
        """Parent, grandparent, … of a bone index."""
        out, p = [], int(self.parents[b])
        while p >= 0:
            out.append(p)
            p = int(self.parents[p])
        return out

    def rest_relative(self, b: int) -> np.ndarray:
        """rest[parent]⁻¹ @ rest[b] (rest[b] for a root bone)."""
        p = int(self.parents[b])
        return self.rest[b] if p < 0 else np.linalg.inv(self.rest[p]) @ self.rest[b]
