"""Test characters: an SMPL-X-named 22-joint rest skeleton (metres, Z up, facing -Y, its left at +X)
and helpers to build it as numpy rest matrices (pure tests) or as a Blender armature (bpy tests)."""
from __future__ import annotations

import numpy as np

JOINTS = ("pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
          "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
          "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
          "left_elbow", "right_elbow", "left_wrist", "right_wrist")
PARENTS = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)

_LEFT = {
    "hip": (0.09, 0.0, 0.88), "knee": (0.10, -0.01, 0.50), "ankle": (0.10, 0.02, 0.09),
    "foot": (0.11, -0.10, 0.03), "collar": (0.07, 0.0, 1.40), "shoulder": (0.18, 0.0, 1.42),
    "elbow": (0.44, 0.0, 1.42), "wrist": (0.68, 0.0, 1.42),
}
_CENTRE = {"pelvis": (0.0, 0.0, 0.95), "spine1": (0.0, 0.01, 1.07), "spine2": (0.0, 0.0, 1.20),
           "spine3": (0.0, 0.0, 1.26), "neck": (0.0, 0.01, 1.48), "head": (0.0, -0.01, 1.60)}
# Where leaf bones' tails point (their heads are the joints).
_LEAF_TAIL = {"head": (0.0, 0.0, 0.18), "left_wrist": (0.08, 0.0, 0.0), "right_wrist": (-0.08, 0.0, 0.0),
              "left_foot": (0.0, -0.06, 0.0), "right_foot": (0.0, -0.06, 0.0)}
PRIMARY = {"pelvis": "spine1", "spine1": "spine2", "spine2": "spine3", "spine3": "neck", "neck": "head",
           "left_hip": "left_knee", "left_knee": "left_ankle", "left_ankle": "left_foot",
           "left_collar": "left_shoulder", "left_shoulder": "left_elbow", "left_elbow": "left_wrist"}
for _k, _v in list(PRIMARY.items()):
    if _k.startswith("left_"):
        PRIMARY["right_" + _k[5:]] = "right_" + _v[5:]


def rest_joints() -> np.ndarray:
    """[22, 3] rest joint positions."""
    out = []
    for name in JOINTS:
        if name in _CENTRE:
            out.append(_CENTRE[name])
        else:
            side, part = name.split("_", 1)
            x, y, z = _LEFT[part]
            out.append((x if side == "left" else -x, y, z))
    return np.array(out, float)


def bone_tails(heads: np.ndarray) -> np.ndarray:
    """Tails [22, 3]: at the primary child's head, or a short leaf offset."""
    idx = {n: i for i, n in enumerate(JOINTS)}
    return np.array([heads[idx[PRIMARY[n]]] if n in PRIMARY else heads[i] + _LEAF_TAIL[n]
                     for i, n in enumerate(JOINTS)])


def bone_matrix(head, tail, roll: float) -> np.ndarray:
    """A rest matrix [4, 4] with Y along head → tail and X/Z turned by `roll` about it."""
    y = np.asarray(tail, float) - head
    y /= np.linalg.norm(y)
    helper = np.array([0, 0, 1.0]) if abs(y[2]) < 0.9 else np.array([1.0, 0, 0])
    x = np.cross(y, helper)
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    c, s = np.cos(roll), np.sin(roll)
    x, z = c * x + s * z, -s * x + c * z
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, head
    return m


def walk_pose(t: np.ndarray, speed: float = 1.2) -> dict:
    """A simple walk cycle: per time t [F] (seconds), root offset [F, 3] and local swing angles (rad)."""
    phase = 2 * np.pi * 0.9 * t
    return {
        "root": np.stack([np.zeros_like(t), -speed * t, 0.02 * np.cos(2 * phase)], -1),
        "hip": 0.45 * np.sin(phase), "knee": 0.35 * (1 - np.cos(phase)), "arm": 0.35 * np.sin(phase),
        "elbow": 0.3 + 0.1 * np.sin(phase),
    }
