"""What the past window read from a rig tells about the shot before forecasting (numpy only): stepped
blocking, and a body height out of the training range."""
from __future__ import annotations

import numpy as np

from ...model.skeleton import SMPLX22
from ..rig.joint_maps import SPINE_JOINTS


def looks_stepped(past: np.ndarray, still: float = 1e-4, min_motion: float = 0.02) -> bool:
    """True when the past [P, J, 3] (metres) moves in jumps with held poses between them, as stepped
    (constant-interpolation) blocking does."""
    steps = np.linalg.norm(np.diff(past, axis=0), axis=-1).max(axis=-1)   # [P-1] largest joint step
    if steps.sum() < min_motion:
        return False
    return float(np.mean(steps < still)) >= 0.4


def body_height(joints: np.ndarray) -> float:
    """Standing height (metres) estimated from bone lengths of one pose [J, 3] (SMPL-X joints):
    legs plus spine and neck, scaled by the SMPL-X mean body's ratio (it does not depend on the pose)."""
    j = SMPLX22.index

    def length(names):
        return sum(float(np.linalg.norm(joints[j(b)] - joints[j(a)])) for a, b in zip(names, names[1:]))

    legs = 0.5 * (length(("left_hip", "left_knee", "left_ankle")) + length(("right_hip", "right_knee", "right_ankle")))
    spine = length(("pelvis",) + SPINE_JOINTS + ("neck", "head"))
    return 1.2 * (legs + spine)
