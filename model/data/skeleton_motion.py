"""A file skeleton's joint positions over time, as the motion-capture readers return them.

`bvh.read_bvh` and `asf_amc.read_asf_amc` both return a `SkeletonMotion`: every joint of the file's
own skeleton (End Sites and leaf-bone ends included), global positions per frame, in the file's own
units and axes (float64). `mocap.load_mocap` maps it to the model's 22 joints.
"""
from __future__ import annotations

import gzip
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class SkeletonMotion:
    joints: tuple[str, ...]              # joint names; End Sites and leaf ends are "<parent>_end"
    parents: tuple[int, ...]             # parent joint index, -1 for the root
    positions: np.ndarray                # [F, N, 3] float64, global, file units and axes
    fps: float
    metres_per_unit: float | None = None  # when the file says (ASF :units); None for BVH
    source: str = ""

    @property
    def frames(self) -> int:
        return len(self.positions)

    def index(self, joint: str) -> int:
        try:
            return self.joints.index(joint)
        except ValueError:
            raise KeyError(f"{self.source or 'motion'} has no joint {joint!r}") from None

    def path_length(self, joint: str, ancestor: str) -> float:
        """Sum of bone lengths from `joint` up the hierarchy to `ancestor`, first frame, file units."""
        i, stop, total = self.index(joint), self.index(ancestor), 0.0
        while i != stop:
            p = self.parents[i]
            if p < 0:
                raise ValueError(f"{self.source}: {ancestor!r} is not above {joint!r} in the hierarchy")
            total += float(np.linalg.norm(self.positions[0, i] - self.positions[0, p]))
            i = p
        return total


def read_text(path) -> str:
    """A text file's contents, gunzipped when the name ends in .gz; any line endings."""
    path = Path(path)
    raw = gzip.decompress(path.read_bytes()) if path.suffix == ".gz" else path.read_bytes()
    return raw.decode("latin-1")


def axis_rotations(angles: np.ndarray, axes: str) -> np.ndarray:
    """Rotation matrices [F, 3, 3] about one axis ("x", "y" or "z"), angles [F] in radians."""
    c, s = np.cos(angles), np.sin(angles)
    one, zero = np.ones_like(c), np.zeros_like(c)
    rows = {"x": ((one, zero, zero), (zero, c, -s), (zero, s, c)),
            "y": ((c, zero, s), (zero, one, zero), (-s, zero, c)),
            "z": ((c, -s, zero), (s, c, zero), (zero, zero, one))}[axes.lower()]
    return np.stack([np.stack(r, -1) for r in rows], -2)


def euler_matrices(angles: np.ndarray, axes: str) -> np.ndarray:
    """R = R_axes[0] @ R_axes[1] @ ... [F, 3, 3] for angles [F, len(axes)] in radians.

    The first axis is outermost: applied to a column vector, the LAST axis rotates first (BVH's
    channel order; ASF/AMC orders are applied first-listed-first, so callers reverse them)."""
    angles = np.asarray(angles, np.float64).reshape(-1, len(axes))
    out = np.broadcast_to(np.eye(3), (len(angles), 3, 3)).copy()
    for k, axis in enumerate(axes):
        out = out @ axis_rotations(angles[:, k], axis)
    return out
