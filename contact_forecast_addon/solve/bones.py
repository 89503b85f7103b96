"""Predicted joint positions → bone transforms of the user's rig (numpy only, no bpy).

Everything here is in armature space (the rig object's local space) and vectorised over frames.
The solve is relative to the last observed pose, so the forecast leaves the animator's pose without
a pop and needs no assumption about bone axes or rolls:

- every driven bone b turns by a rotation D_b: its primary child's head moves from where it was in
  the last observed frame to the predicted direction (swing, exact), and it turns about that direction
  by a twist cue (the hip axis for the pelvis, hip→shoulder axes along the spine, the bend plane of
  arms and legs) or follows its parent's turn when there is no cue;
- bones between mapped bones, ancestors, and leaf bones (head, hands, toes) keep their last observed
  local transform; the rig's bone lengths are never changed;
- one bone (the pelvis bone, or its nearest ancestor that is not connected) is translated so the
  pelvis lands on the predicted root;
- optionally, two-bone IK pins feet and hands to predicted contact points.

Blender's pose formula with default inheritance: pose[b] = pose[parent] @ rest[parent]⁻¹ @ rest[b] @ basis[b].
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...model.skeleton import SMPLX22
from ..errors import ForecastError
from ..rig.arrays import RigArrays
from ..rig.joint_maps import ResolvedJointMap, chain_target_weights
from ..rig.rotations import axis_angle_matrix, nearest_rotation, normalize, rotation_between, signed_angle_about

# Where a joint's bone points: its head → this joint's head (SMPL-X names).
PRIMARY_CHILD = {
    "neck": "head",
    "left_collar": "left_shoulder", "right_collar": "right_shoulder",
    "left_shoulder": "left_elbow", "right_shoulder": "right_elbow",
    "left_elbow": "left_wrist", "right_elbow": "right_wrist",
    "left_hip": "left_knee", "right_hip": "right_knee",
    "left_knee": "left_ankle", "right_knee": "right_ankle",
    "left_ankle": "left_foot", "right_ankle": "right_foot",
}
LEAF_JOINTS = ("head", "left_wrist", "right_wrist", "left_foot", "right_foot")
# Twist cues: limbs turn with their bend plane (root, middle, end joints).
BEND_CUES = {
    "left_shoulder": ("left_shoulder", "left_elbow", "left_wrist"),
    "left_elbow": ("left_shoulder", "left_elbow", "left_wrist"),
    "right_shoulder": ("right_shoulder", "right_elbow", "right_wrist"),
    "right_elbow": ("right_shoulder", "right_elbow", "right_wrist"),
    "left_hip": ("left_hip", "left_knee", "left_ankle"),
    "left_knee": ("left_hip", "left_knee", "left_ankle"),
    "right_hip": ("right_hip", "right_knee", "right_ankle"),
    "right_knee": ("right_hip", "right_knee", "right_ankle"),
}
# Limbs the contact cleanup pins: (contact joint, upper, lower, end) — the end bone keeps its
# orientation, so a foot pinned at its toe joint keeps the predicted foot direction.
CONTACT_LIMBS = (
    ("left_foot", "left_hip", "left_knee", "left_ankle"),
    ("right_foot", "right_hip", "right_knee", "right_ankle"),
    ("left_wrist", "left_shoulder", "left_elbow", "left_wrist"),
    ("right_wrist", "right_shoulder", "right_elbow", "right_wrist"),
)
_BEND_MIN, _BEND_FULL = np.sin(np.radians(5.0)), np.sin(np.radians(20.0))


@dataclass
class DrivenBone:
    bone: int
    primary: int                 # target bone index whose head this bone points at
    cue: tuple = ("follow",)     # ("follow",) | ("axis", [(joint_a, joint_b, weight), ...]) | ("bend", (a, b, c))


@dataclass
class DrivePlan:
    """Which bones a forecast moves and how, for one rig and joint map."""
    rig: RigArrays
    driven: list                 # DrivenBone, parents before children
    leaves: list                 # mapped bones that keep their last local transform
    keyed: list                  # every bone whose transform is written, parents before children
    root_bone: int               # the pelvis bone
    location_bone: int           # the bone translated to place the pelvis
    target_bones: list           # bones with a target head position
    target_weights: np.ndarray   # [len(target_bones), J]: target heads = weights @ joints
    limbs: list = field(default_factory=list)   # (contact joint index, upper, lower, end bone, effector bone)

    def targets(self, joints: np.ndarray) -> np.ndarray:
        """Model joints [..., J, 3] → target heads [..., len(target_bones), 3]."""
        return np.einsum("tj,...jc->...tc", self.target_weights, joints)

    def driven_ancestor(self, b: int) -> int | None:
        driven = {d.bone for d in self.driven}
        for a in self.rig.ancestors(b):
            if a in driven:
                return a
        return None


def _topological(rig: RigArrays, bones) -> list[int]:
    depth = {b: len(rig.ancestors(b)) for b in bones}
    return sorted(bones, key=lambda b: (depth[b], b))


def build_drive_plan(jmap: ResolvedJointMap, rig: RigArrays, rig_name: str = "the armature") -> DrivePlan:
    """The driven bones, their targets and cues, the bones to key; checks the hierarchy fits."""
    sk = SMPLX22
    jb = {j: rig.index(name) for j, name in jmap.bones.items()}
    chain = [rig.index(n) for n in jmap.spine_chain]              # pelvis … neck
    chain_w = chain_target_weights(jmap)                           # [C, J]

    targets: dict[int, np.ndarray] = {}
    for j, b in jb.items():
        w = np.zeros(sk.num_joints)
        w[sk.index(j)] = 1.0
        targets[b] = w
    for c, b in enumerate(chain):
        targets[b] = chain_w[c]
    target_bones = sorted(targets)
    target_weights = np.stack([targets[b] for b in target_bones])

    hip_axis = ("left_hip", "right_hip")
    shoulder_axis = ("left_shoulder", "right_shoulder")
    driven = []
    # The spine: each chain bone points at the next chain bone's head that does not start on it (capture
    # skeletons start the lower back on the pelvis, the neck on the chest's end); one with none follows.
    fractions = jmap.chain_fractions
    for c, b in enumerate(chain[:-1]):
        ahead = [n for n, f in zip(chain[c + 1:], fractions[c + 1:]) if f - fractions[c] > 1e-6]
        if not ahead:
            continue
        g = float(fractions[c])
        if c == 0:
            cue = ("axis", [(*hip_axis, 1.0)])
        else:
            cue = ("axis", [(*hip_axis, 1.0 - g), (*shoulder_axis, g)])
        driven.append(DrivenBone(b, ahead[0], cue))
    for j, child in PRIMARY_CHILD.items():
        cue = ("bend", BEND_CUES[j]) if j in BEND_CUES else ("follow",)
        driven.append(DrivenBone(jb[j], jb[child], cue))
    for d in driven:
        if d.bone not in rig.ancestors(d.primary):
            raise ForecastError(
                f"{rig_name}: bone {rig.names[d.primary]!r} is not below bone {rig.names[d.bone]!r} in the "
                f"bone hierarchy, so turning {rig.names[d.bone]!r} cannot move it; check the joint map")
    leaves = [jb[j] for j in LEAF_JOINTS]
    keyed = set(d.bone for d in driven) | set(leaves)
    for b in list(keyed):
        keyed.update(rig.ancestors(b))
    driven = sorted(driven, key=lambda d: len(rig.ancestors(d.bone)))

    root = jb["pelvis"]
    location = root
    while bool(rig.connected[location]) and rig.parents[location] >= 0:
        location = int(rig.parents[location])
    if bool(rig.connected[location]):
        raise ForecastError(f"{rig_name}: the pelvis bone {rig.names[root]!r} is connected to its parents "
                            f"all the way up, so it cannot be moved; disconnect it (Edit Mode › Bone › Connected)")

    limbs = []
    for contact, upper, lower, end in CONTACT_LIMBS:
        effector = jb[contact]
        limbs.append((sk.index(contact), jb[upper], jb[lower], jb[end], effector))
    return DrivePlan(rig=rig, driven=driven, leaves=leaves, keyed=_topological(rig, keyed),
                     root_bone=root, location_bone=location, target_bones=target_bones,
                     target_weights=target_weights, limbs=limbs)


# -- the solve --------------------------------------------------------------------------------------------

def _cue_vector(cue, joints: np.ndarray, sk=SMPLX22) -> tuple[np.ndarray, np.ndarray]:
    """A cue's direction [..., 3] and its reliability [...] in 0..1, from model joints [..., J, 3]."""
    kind = cue[0]
    if kind == "axis":
        v = 0.0
        for a, b, w in cue[1]:
            v = v + w * normalize(joints[..., sk.index(a), :] - joints[..., sk.index(b), :])
        return v, np.ones(joints.shape[:-2])
    a, b, c = (joints[..., sk.index(n), :] for n in cue[1])
    u, v = b - a, c - b
    n = np.cross(u, v)
    sin_bend = np.linalg.norm(n, axis=-1) / np.maximum(np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1), 1e-12)
    weight = np.clip((sin_bend - _BEND_MIN) / (_BEND_FULL - _BEND_MIN), 0.0, 1.0)
    return n, weight * weight * (3 - 2 * weight)


def solve_rotations(plan: DrivePlan, last_pose: np.ndarray, joints_last: np.ndarray,
                    joints: np.ndarray) -> dict[int, np.ndarray]:
    """Armature-space 3×3 pose matrices [T, 3, 3] of every driven bone.

    last_pose [B, 4, 4]: the pose at the last observed frame; joints_last [J, 3]: the model joints read
    from it; joints [T, J, 3]: the predicted joints, both in armature space.
    """
    t_count = joints.shape[0]
    tgt_last = dict(zip(plan.target_bones, plan.targets(joints_last)))
    tgt = dict(zip(plan.target_bones, np.moveaxis(plan.targets(joints), -2, 0)))
    eye = np.broadcast_to(np.eye(3), (t_count, 3, 3))
    delta: dict[int, np.ndarray] = {}
    for d in plan.driven:
        parent = plan.driven_ancestor(d.bone)
        base = delta[parent] if parent is not None else eye
        v_last = tgt_last[d.primary] - tgt_last[d.bone]
        v = tgt[d.primary] - tgt[d.bone]
        turned = np.einsum("...ij,...j->...i", base, v_last)
        rot = rotation_between(turned, v) @ base
        if d.cue[0] != "follow":
            c_last, w_last = _cue_vector(d.cue, joints_last)
            c, w = _cue_vector(d.cue, joints)
            turned_cue = np.einsum("...ij,...j->...i", rot, normalize(c_last))
            angle, across = signed_angle_about(turned_cue, normalize(c), v)
            # A cue nearly along the bone says nothing about its twist: fade it out below ~12°.
            usable = np.clip(across / 0.2, 0.0, 1.0)
            rot = axis_angle_matrix(normalize(v), angle * w_last * w * usable) @ rot
        delta[d.bone] = rot
    return {b: r @ last_pose[b, :3, :3] for b, r in delta.items()}


def plain_basis(rig: RigArrays, pose: np.ndarray, bones) -> np.ndarray:
    """Local basis matrices [B, 4, 4] that give `bones` their armature-space poses `pose` [B, 4, 4]
    under plain inheritance (the formula above; identity for the other bones). For bones posed by
    constraints this is their pose as if keyed: compose_pose then carries each rigidly with its
    parent, as it was posed."""
    bones = np.asarray(bones, int)
    parents = rig.parents[bones]
    frames = rig.rest[bones].copy()
    child = parents >= 0
    frames[child] = pose[parents[child]] @ np.linalg.inv(rig.rest[parents[child]]) @ rig.rest[bones[child]]
    out = np.broadcast_to(np.eye(4), pose.shape).copy()
    out[bones] = np.linalg.solve(frames, pose[bones])
    return out


def compose_pose(plan: DrivePlan, last_basis: np.ndarray, rotations: dict[int, np.ndarray],
                 root_target: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics of the keyed bones: local basis [T, B, 4, 4] and pose [T, B, 4, 4].

    Driven bones take the armature-space 3×3 in `rotations` (their heads follow their parents);
    other keyed bones keep `last_basis`; the location bone is moved so the root bone's head lands on
    `root_target` [T, 3] (armature space) when given.
    """
    rig = plan.rig
    t_count = next(iter(rotations.values())).shape[0]
    nb = len(rig.names)
    basis = np.broadcast_to(last_basis, (t_count, nb, 4, 4)).copy()
    pose = np.zeros((t_count, nb, 4, 4))
    frame_of: dict[int, np.ndarray] = {}
    for b in plan.keyed:
        p = int(rig.parents[b])
        parent_pose = pose[:, p] if p >= 0 else np.broadcast_to(np.eye(4), (t_count, 4, 4))
        a = parent_pose @ rig.rest_relative(b)                       # [T, 4, 4]
        frame_of[b] = a
        if b in rotations:
            basis[:, b, :3, :3] = np.linalg.solve(a[:, :3, :3], rotations[b])
        pose[:, b] = a @ basis[:, b]
    if root_target is not None:
        shift = root_target - pose[:, plan.root_bone, :3, 3]
        lb = plan.location_bone
        basis[:, lb, :3, 3] += np.linalg.solve(frame_of[lb][:, :3, :3], shift[..., None])[..., 0]
        moved = [b for b in plan.keyed if b == lb or lb in rig.ancestors(b)]
        sub = pose[:, moved]
        sub[..., :3, 3] += shift[:, None, :]
        pose[:, moved] = sub
    return basis, pose


def rotation_of_basis(basis: np.ndarray) -> np.ndarray:
    """The rotation part [..., 3, 3] of local basis matrices (scale removed)."""
    return nearest_rotation(basis[..., :3, :3])


def blend_from_past(past: np.ndarray, forecast: np.ndarray, frames: int) -> np.ndarray:
    """Ease the forecast [T, J, 3] out of the past [P, J, 3] (same rate) over `frames` frames.

    The first forecast frame continues the last observed step exactly; the gap to the network's own
    first frame fades out with a cosine over `frames` frames, leaving later frames untouched.
    """
    if frames <= 0 or len(past) < 2:
        return np.array(forecast, float)
    expected = past[-1] + (past[-1] - past[-2])
    gap = forecast[0] - expected
    t = np.arange(len(forecast), dtype=float)
    w = np.where(t < frames, 0.5 * (1 + np.cos(np.pi * t / frames)), 0.0)
    return forecast - w[:, None, None] * gap[None]
