"""A rig's rest state as arrays (numpy only): bone names, parents, rest matrices, connections."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class RigArrays:
    """The rig's rest state: bone names, parents (-1: none), rest matrices [B, 4, 4] (armature space),
    and which bones are connected to their parent (cannot be translated)."""
    names: list
    parents: np.ndarray
    rest: np.ndarray
    connected: np.ndarray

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
