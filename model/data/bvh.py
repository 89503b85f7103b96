"""Biovision BVH files: the hierarchy, the motion, and every joint's global position per frame.

Any channel layout per joint: position channels on any joint replace that joint's OFFSET components
(as Blender's importer reads them), rotation channels compose in the order they are listed
(`Zrotation Xrotation Yrotation` is R = Rz Rx Ry, applied to column vectors), any of the six Euler
orders. End Sites become joints named "<parent>_end". Units and axes are the file's own.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .skeleton_motion import SkeletonMotion, euler_matrices, read_text

_POSITIONS = {"xposition": 0, "yposition": 1, "zposition": 2}
_ROTATIONS = {"xrotation": "x", "yrotation": "y", "zrotation": "z"}


@dataclass
class BvhJoint:
    name: str
    parent: int
    offset: np.ndarray                                   # [3] file units, parent frame
    channels: list[str] = field(default_factory=list)    # lower case, file order
    first_channel: int = 0                               # column of channels[0] in a motion line


def _parse_hierarchy(tokens: list[str], source: str) -> tuple[list[BvhJoint], int]:
    """Joints in file order (parents first) and the index of the token after the hierarchy."""
    joints, stack, i, n_channels = [], [], 0, 0
    while i < len(tokens):
        word = tokens[i]
        if word in ("ROOT", "JOINT"):
            parent = stack[-1] if stack else -1
            joints.append(BvhJoint(tokens[i + 1], parent, np.zeros(3)))
            i += 2
        elif word == "End":
            parent = stack[-1]
            joints.append(BvhJoint(joints[parent].name + "_end", parent, np.zeros(3)))
            i += 2
        elif word == "{":
            stack.append(len(joints) - 1)
            i += 1
        elif word == "}":
            stack.pop()
            i += 1
        elif word == "OFFSET":
            joints[stack[-1]].offset = np.array(tokens[i + 1:i + 4], np.float64)
            i += 4
        elif word == "CHANNELS":
            count = int(tokens[i + 1])
            joint = joints[stack[-1]]
            joint.channels = [c.lower() for c in tokens[i + 2:i + 2 + count]]
            joint.first_channel, n_channels = n_channels, n_channels + count
            i += 2 + count
        elif word == "MOTION":
            if stack:
                raise ValueError(f"{source}: unbalanced braces in the BVH hierarchy")
            return joints, i + 1
        else:
            raise ValueError(f"{source}: unexpected {word!r} in the BVH hierarchy")
    raise ValueError(f"{source} has no MOTION section: is it a BVH file?")


def _parse_motion(tokens: list[str], n_channels: int, source: str) -> tuple[np.ndarray, float]:
    """The channel values [F, C] float64 and the frame time in seconds."""
    if tokens[:1] != ["Frames:"] or tokens[2:4] != ["Frame", "Time:"]:
        raise ValueError(f"{source}: MOTION must start with 'Frames:' and 'Frame Time:' lines")
    frames, frame_time = int(tokens[1]), float(tokens[4])
    values = np.array(tokens[5:], np.float64)
    if len(values) != frames * n_channels:
        raise ValueError(f"{source}: {frames} frames of {n_channels} channels need {frames * n_channels} "
                         f"values, the file has {len(values)}")
    return values.reshape(frames, n_channels), frame_time


def _local_translation(joint: BvhJoint, motion: np.ndarray) -> np.ndarray:
    """[F, 3]: the OFFSET, with each position channel's value in place of its component."""
    out = np.broadcast_to(joint.offset, (len(motion), 3)).copy()
    for k, channel in enumerate(joint.channels):
        if channel in _POSITIONS:
            out[:, _POSITIONS[channel]] = motion[:, joint.first_channel + k]
    return out


def _local_rotation(joint: BvhJoint, motion: np.ndarray) -> np.ndarray | None:
    """[F, 3, 3] from the rotation channels in their file order (degrees), None without any."""
    columns = [joint.first_channel + k for k, c in enumerate(joint.channels) if c in _ROTATIONS]
    if not columns:
        return None
    axes = "".join(_ROTATIONS[c] for c in joint.channels if c in _ROTATIONS)
    return euler_matrices(np.radians(motion[:, columns]), axes)


def forward_kinematics(joints: list[BvhJoint], motion: np.ndarray) -> np.ndarray:
    """Global joint positions [F, N, 3] float64 for channel values [F, C]."""
    frames = len(motion)
    positions = np.zeros((frames, len(joints), 3))
    rotations = np.zeros((frames, len(joints), 3, 3))
    for j, joint in enumerate(joints):
        t = _local_translation(joint, motion)
        r = _local_rotation(joint, motion)
        r = np.broadcast_to(np.eye(3), (frames, 3, 3)) if r is None else r
        if joint.parent < 0:
            positions[:, j], rotations[:, j] = t, r
        else:
            parent_r = rotations[:, joint.parent]
            positions[:, j] = positions[:, joint.parent] + np.einsum("fij,fj->fi", parent_r, t)
            rotations[:, j] = parent_r @ r
    return positions


def read_bvh(path) -> SkeletonMotion:
    """Every joint's global position per frame of a .bvh or .bvh.gz file (file units and axes)."""
    path = Path(path)
    tokens = read_text(path).split()
    if tokens[:1] != ["HIERARCHY"]:
        raise ValueError(f"{path} is not a BVH file: it does not start with HIERARCHY")
    joints, end = _parse_hierarchy(tokens[1:], str(path))
    n_channels = sum(len(j.channels) for j in joints)
    motion, frame_time = _parse_motion(tokens[1 + end:], n_channels, str(path))
    if frame_time <= 0:
        raise ValueError(f"{path}: Frame Time must be positive, got {frame_time}")
    return SkeletonMotion(joints=tuple(j.name for j in joints), parents=tuple(j.parent for j in joints),
                          positions=forward_kinematics(joints, motion), fps=_frame_rate(frame_time),
                          source=str(path))


def _frame_rate(frame_time: float) -> float:
    # Frame times are written rounded (0.008333): 120.005 fps is 120.
    fps = 1.0 / frame_time
    return float(round(fps)) if abs(fps - round(fps)) < 0.01 else fps
