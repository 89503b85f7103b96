"""Which joint of a motion-capture skeleton is which of the model's 22 SMPL-X body joints.

One `Correspondence` per skeleton family (the table in docs/motion_capture.md),
found from the joint names, or read from a studio's JSON file:

    {"joints": {"pelvis": "Hips", "left_hip": "LeftUpLeg", ...}, "up": "y", "scale": 0.01}

"up" is the file's up axis ("y" or "z", default "y"); "scale" is metres per file unit (default:
from the body size). spine1..3 may be named; where they are not, they are placed along the chain
pelvis -> "spine" joints (a list, optional) -> neck at SMPL-X's rest proportions, because mocap
skeletons have two spine joints (CMU, Daz) or a first one at the pelvis (MotionBuilder).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..skeleton import SMPLX22
from .skeleton_motion import SkeletonMotion

CMU_UNIT = 0.0254 / 0.45          # metres per CMU length unit (ASF `:units length 0.45`)
SPINE_JOINTS = ("spine1", "spine2", "spine3")
# Arc-length fractions of spine1..3 on the pelvis -> neck chain: the SMPL-X neutral layout, as the
# synthetic character's template has it (model/world/character.py: 0.11, 0.135, 0.055, 0.20 m).
SPINE_FRACTIONS = (0.22, 0.49, 0.60)


@dataclass(frozen=True)
class Correspondence:
    name: str
    joints: dict[str, str]                 # SMPL-X joint -> file joint; alternatives as "a|b"
    spine: tuple[str, ...] = ()            # file joints strictly between pelvis and neck
    metres_per_unit: float | None = None   # given (a JSON "scale"); None: from the file or the body size
    usual_metres_per_unit: float | None = None   # the flavour's unit, kept when the body size agrees
    up: str = "y"
    tpose_first_frame: bool = False        # the cgspeed conversions add a T-pose as frame 1

    def missing(self, names) -> list[str]:
        """The file joints this correspondence needs that `names` lacks."""
        wanted = [*self.joints.values(), *self.spine]
        return [w for w in wanted if not any(a in names for a in w.split("|"))]


def _sided(centre: dict[str, str], left: dict[str, str], to_right) -> dict[str, str]:
    table = dict(centre)
    for joint, name in left.items():
        table["left_" + joint], table["right_" + joint] = name, to_right(name)
    return table


def _lr(name: str) -> str:
    return "r" + name[1:]


def _left_right(name: str) -> str:
    return name.replace("Left", "Right")


_LIMBS = ("hip", "knee", "ankle", "foot", "collar", "shoulder", "elbow", "wrist")

CMU = Correspondence(
    "CMU ASF/AMC (and BVH with CMU names)",
    _sided({"pelvis": "root|hip", "neck": "lowerneck", "head": "head"},
           dict(zip(_LIMBS, ("lfemur", "ltibia", "lfoot", "ltoes", "lclavicle", "lhumerus", "lradius",
                             "lwrist"))), _lr),
    spine=("upperback", "thorax"), usual_metres_per_unit=CMU_UNIT)
MOTIONBUILDER = Correspondence(
    "cgspeed MotionBuilder-friendly BVH",
    _sided({"pelvis": "Hips", "neck": "Neck", "head": "Head"},
           dict(zip(_LIMBS, ("LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "LeftShoulder", "LeftArm",
                             "LeftForeArm", "LeftHand"))), _left_right),
    spine=("Spine", "Spine1"), usual_metres_per_unit=CMU_UNIT, tpose_first_frame=True)
MAX3DS = Correspondence(
    "cgspeed 3dsMax-friendly BVH",
    _sided({"pelvis": "Hips", "neck": "lowerneck", "head": "Head"},
           dict(zip(_LIMBS, ("LeftHip", "LeftKnee", "LeftAnkle", "LeftToe", "LeftCollar", "LeftShoulder",
                             "LeftElbow", "LeftWrist"))), _left_right),
    spine=("Chest", "Chest2"), usual_metres_per_unit=CMU_UNIT, tpose_first_frame=True)
DAZ = Correspondence(
    "cgspeed Daz-friendly BVH",
    _sided({"pelvis": "hip", "neck": "neck", "head": "head"},
           dict(zip(_LIMBS, ("lThigh", "lShin", "lFoot", "lFoot_end", "lCollar", "lShldr", "lForeArm",
                             "lHand"))), _lr),
    spine=("abdomen", "chest"), usual_metres_per_unit=0.01, tpose_first_frame=True)
FAMILIES = (CMU, MOTIONBUILDER, MAX3DS, DAZ)


def detect_correspondence(motion: SkeletonMotion) -> Correspondence:
    """The family whose every joint the file has, or an error naming what to do."""
    for family in FAMILIES:
        if not family.missing(motion.joints):
            return family
    closest = min(FAMILIES, key=lambda f: len(f.missing(motion.joints)))
    raise ValueError(f"{motion.source}: the skeleton is none of the known families (closest: {closest.name}, "
                     f"which needs {', '.join(closest.missing(motion.joints))}); write a correspondence "
                     f"JSON file ({{\"joints\": {{\"pelvis\": ..., ...}}}}) and pass it")


def read_correspondence(path) -> Correspondence:
    """A studio skeleton's correspondence from its JSON file (see the module docstring)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"cannot read the correspondence file {path}: {e}") from None
    joints = data.get("joints", {}) if isinstance(data, dict) else {}
    named = set(SMPLX22.joints) - set(SPINE_JOINTS)
    if not named <= set(joints) or not set(joints) <= set(SMPLX22.joints):
        raise ValueError(f"{path}: 'joints' must name every SMPL-X joint ({', '.join(sorted(named - set(joints)))}"
                         f" missing; unknown: {', '.join(sorted(set(joints) - set(SMPLX22.joints))) or 'none'})")
    if data.get("up", "y") not in ("y", "z"):
        raise ValueError(f"{path}: 'up' must be \"y\" or \"z\", not {data['up']!r}")
    return Correspondence(f"correspondence {path.name}", dict(joints), spine=tuple(data.get("spine", ())),
                          metres_per_unit=data.get("scale"), up=data.get("up", "y"))


def _position(motion: SkeletonMotion, name: str) -> np.ndarray:
    for alternative in name.split("|"):
        if alternative in motion.joints:
            return motion.positions[:, motion.index(alternative)]
    raise KeyError(f"{motion.source} has no joint {name!r}")


def joint_name(motion: SkeletonMotion, correspondence: Correspondence, joint: str) -> str:
    """The file's joint name for an SMPL-X joint (not for spine1..3 placed along the chain)."""
    return next(a for a in correspondence.joints[joint].split("|") if a in motion.joints)


def along_chain(chain: np.ndarray, fractions) -> np.ndarray:
    """Points [F, len(fractions), 3] at arc-length fractions of polylines chain [F, K, 3]."""
    seg = np.linalg.norm(np.diff(chain, axis=1), axis=-1)                       # [F, K-1]
    cum = np.concatenate([np.zeros((len(chain), 1)), np.cumsum(seg, 1)], 1)    # [F, K]
    out = []
    for fraction in fractions:
        target = fraction * cum[:, -1:]
        k = np.clip((cum[:, 1:] < target).sum(1), 0, seg.shape[1] - 1)        # segment index [F]
        rows = np.arange(len(chain))
        t = (target[:, 0] - cum[rows, k]) / np.maximum(seg[rows, k], 1e-12)
        out.append(chain[rows, k] + t[:, None] * (chain[rows, k + 1] - chain[rows, k]))
    return np.stack(out, 1)


def to_smplx22(motion: SkeletonMotion, correspondence: Correspondence) -> np.ndarray:
    """The 22 SMPL-X joints [F, 22, 3] float64 (file units and axes) of a file skeleton's motion."""
    out = np.zeros((motion.frames, SMPLX22.num_joints, 3))
    for joint, name in correspondence.joints.items():
        out[:, SMPLX22.index(joint)] = _position(motion, name)
    if not set(SPINE_JOINTS) <= set(correspondence.joints):
        inner = [_position(motion, n) for n in correspondence.spine]
        chain = np.stack([out[:, SMPLX22.index("pelvis")], *inner, out[:, SMPLX22.index("neck")]], 1)
        spine = along_chain(chain, SPINE_FRACTIONS)
        for k, joint in enumerate(SPINE_JOINTS):
            out[:, SMPLX22.index(joint)] = spine[:, k]
    return out
