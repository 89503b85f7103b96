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

from ..model.skeleton import SMPLX22
from .errors import ForecastError
from .joint_maps import SPINE_JOINTS, ResolvedJointMap, chain_target_weights
from .rotations import axis_angle_matrix, nearest_rotation, normalize, rotation_between, signed_angle_about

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
class RigArrays:
    """The rig's rest state: bone names, parents (-1: none), rest matrices [B, 4, 4] (armature space),
    and which bones are connected to their parent (cannot be translated)."""
    names: list
    parents: np.ndarray
    rest: np.ndarray
    connected: np.ndarray

    def index(self, name: str) -> int:
        return self.names.index(name)

    def ancestors(self, b: int) -> list[int]:
        out, p = [], int(self.parents[b])
        while p >= 0:
            out.append(p)
            p = int(self.parents[p])
        return out

    def rest_relative(self, b: int) -> np.ndarray:
        """rest[parent]⁻¹ @ rest[b] (rest[b] for a root bone)."""
        p = int(self.parents[b])
        return self.rest[b] if p < 0 else np.linalg.inv(self.rest[p]) @ self.rest[b]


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
    joint_bones: dict            # joint name -> bone index (one-to-one joints)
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
    # The spine: each chain bone points at the next chain bone's head.
    for c, b in enumerate(chain[:-1]):
        g = float(jmap.chain_fractions[c])
        if c == 0:
            cue = ("axis", [(*hip_axis, 1.0)])
        else:
            cue = ("axis", [(*hip_axis, 1.0 - g), (*shoulder_axis, g)])
        driven.append(DrivenBone(b, chain[c + 1], cue))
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
                     target_weights=target_weights, joint_bones=jb, limbs=limbs)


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


def two_bone_ik(root: np.ndarray, mid: np.ndarray, end: np.ndarray, target: np.ndarray,
                pole_hint: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Rotations [..., 3, 3] for the upper and lower bone of a limb so `end` reaches `target`.

    root, mid, end, target [..., 3]. Bone lengths are kept; the limb bends in the plane it bends in
    now (toward the current middle joint); an unreachable target is approached as far as the limb
    reaches. A straight limb bends toward `pole_hint` [..., 3] (for a leg: where the toes point).
    The lower rotation applies after the upper one: new lower = R_lower @ R_upper @ old lower.
    """
    l1 = np.linalg.norm(mid - root, axis=-1)
    l2 = np.linalg.norm(end - mid, axis=-1)
    to_target = target - root
    dist = np.linalg.norm(to_target, axis=-1)
    reach = np.clip(dist, np.abs(l1 - l2) + 1e-6, l1 + l2 - 1e-6)
    u = normalize(np.where((dist > 1e-9)[..., None], to_target, end - root))
    def across(v):
        return v - np.sum(v * u, -1, keepdims=True) * u

    pole = across(mid - root)
    candidates = [across(pole_hint)] if pole_hint is not None else []
    candidates.append(np.cross(u, np.where(np.abs(u[..., 2:]) < 0.9, [0, 0, 1.0], [1.0, 0, 0])))
    for cand in candidates:
        weak = np.linalg.norm(pole, axis=-1) < 1e-3 * np.maximum(l1, 1e-9)
        pole = np.where(weak[..., None], cand, pole)
    pole = normalize(pole)
    cos_a = np.clip((l1 ** 2 + reach ** 2 - l2 ** 2) / (2 * l1 * reach), -1.0, 1.0)
    sin_a = np.sqrt(1 - cos_a ** 2)
    new_mid = root + l1[..., None] * (cos_a[..., None] * u + sin_a[..., None] * pole)
    new_end = root + reach[..., None] * u
    r_upper = rotation_between(mid - root, new_mid - root)
    turned_lower = np.einsum("...ij,...j->...i", r_upper, end - mid)
    r_lower = rotation_between(turned_lower, new_end - new_mid)
    return r_upper, r_lower


def contact_pins(flags: np.ndarray, points: np.ndarray, ramp: int = 3, split: float = 0.05,
                 start: np.ndarray | None = None, near: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Where one foot or hand is pinned, frame by frame: weights [F] in 0..1 and targets [F, 3].

    flags [F] (in contact), points [F, 3] (its predicted contact points). Each run of contact frames
    pins to one point (its first contact point), so a planted foot does not slide from one scene
    point to the next; a run whose contact point moves more than `split` starts a new pin. The weight
    ramps in and out over `ramp` frames around each run. `start` [3]: where the limb is at the first
    frame, so a run that begins more than `near` away from it eases in instead of jumping.
    Distances are in the units of `points`.
    """
    f_count = len(flags)
    weights = np.zeros(f_count)
    targets = np.zeros((f_count, 3))
    runs = []
    t = 0
    while t < f_count:
        if not flags[t]:
            t += 1
            continue
        anchor, s = points[t], t
        while t < f_count and flags[t] and np.linalg.norm(points[t] - anchor) <= split:
            t += 1
        runs.append((s, t, anchor))
    for s, e, anchor in runs:
        weights[s:e] = 1.0
        targets[s:e] = anchor
        for k in range(1, ramp + 1):
            w = 1.0 - k / (ramp + 1)
            for f in (s - k, e - 1 + k):
                if 0 <= f < f_count and w > weights[f]:
                    weights[f], targets[f] = w, anchor
        if s == 0 and start is not None and ramp > 0 and np.linalg.norm(start - anchor) > near:
            for k in range(min(ramp, e)):
                weights[k] = (k + 1) / (ramp + 1)
    return weights, targets


def ground_lift(feet: np.ndarray, points: np.ndarray, radius: float, reach: float) -> np.ndarray:
    """How far one foot must rise at each frame so that none of its joints is below the scene beneath it.

    feet [K, F, 3]: the foot's joints (ankle, toe) per frame; points [N, 3] scene points; both in one
    Z-up frame and unit. The surface beneath a joint is the highest point within `radius`
    horizontally and at most `reach` above it (a table overhead is not the floor). Returns [K] >= 0,
    spread over two frames each way and smoothed, so the lift eases in and out.
    """
    k_count, f_count = feet.shape[:2]
    if not len(points):
        return np.zeros(k_count)
    flat = feet.reshape(-1, 3)
    d2 = ((flat[:, None, :2] - points[None, :, :2]) ** 2).sum(-1)            # [K*F, N]
    ok = (d2 <= radius * radius) & (points[None, :, 2] <= flat[:, 2:3] + reach)
    surface = np.where(ok, points[None, :, 2], -np.inf).max(axis=1)
    depth = np.where(np.isfinite(surface), surface - flat[:, 2], 0.0).reshape(k_count, f_count)
    lift = np.clip(depth, 0.0, None).max(axis=1)
    padded = np.pad(lift, 2, mode="edge")
    spread = np.lib.stride_tricks.sliding_window_view(padded, 5).max(axis=1)
    return np.maximum(np.convolve(np.pad(spread, 2, mode="edge"), np.ones(5) / 5, mode="valid"), lift)


def apply_contact_ik(plan: DrivePlan, rotations: dict[int, np.ndarray], pose: np.ndarray,
                     pins: list[tuple[np.ndarray, np.ndarray]]) -> dict[int, np.ndarray]:
    """Turn the upper and lower bone of each limb so its effector reaches its pin.

    pose [T, B, 4, 4] from `compose_pose`; pins: per plan.limbs entry, (weights [T], targets [T, 3])
    in armature space. The limb's end bone keeps its armature-space orientation.
    """
    out = dict(rotations)
    for (_, upper, lower, end, effector), (weights, target) in zip(plan.limbs, pins):
        frames = np.flatnonzero(weights > 0)
        if not len(frames):
            continue
        w = weights[frames, None]
        root_p = pose[frames, upper, :3, 3]
        mid_p = pose[frames, lower, :3, 3]
        end_p = pose[frames, end, :3, 3]
        eff_p = pose[frames, effector, :3, 3]
        goal = (1 - w) * eff_p + w * target[frames]
        end_goal = goal - (eff_p - end_p)               # the end bone keeps its orientation
        r_up, r_low = two_bone_ik(root_p, mid_p, end_p, end_goal, pole_hint=eff_p - end_p)
        for b, r in ((upper, r_up), (lower, r_low @ r_up)):
            new = out[b].copy()
            new[frames] = r @ out[b][frames]
            out[b] = new
    return out


def rotation_of_basis(basis: np.ndarray) -> np.ndarray:
    """The rotation part [..., 3, 3] of local basis matrices (scale removed)."""
    return nearest_rotation(basis[..., :3, :3])


# -- time: blending out of the last pose, resampling --------------------------------------------------------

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


def past_frames(frame: int, scene_fps: float, model_fps: float, count: int, first_frame: int
                ) -> tuple[np.ndarray, int]:
    """Scene frames (fractional) of the `count` model frames ending at `frame`, and how many of them
    fall before `first_frame` (they are clamped to it: padding with the first pose)."""
    step = scene_fps / model_fps
    frames = frame - (count - 1 - np.arange(count)) * step
    before = int(np.sum(frames < first_frame - 1e-6))
    return np.maximum(frames, first_frame), before


def forecast_frame_count(frames: int, scene_fps: float, model_fps: float) -> int:
    """How many scene frames `frames` model frames last (at least one)."""
    return max(1, int(np.floor(frames * scene_fps / model_fps + 1e-6)))


def resample_forecast(last: np.ndarray, forecast: np.ndarray, model_fps: float, scene_fps: float,
                      count: int) -> np.ndarray:
    """Forecast values [T, ...] at model frames 1..T after `last` [...] (model frame 0) → values at
    scene frames 1..count, linearly interpolated in time."""
    series = np.concatenate([np.asarray(last, float)[None], forecast], 0)
    t_model = np.arange(len(series)) / model_fps
    t_scene = np.arange(1, count + 1) / scene_fps
    flat = series.reshape(len(series), -1)
    out = np.stack([np.interp(t_scene, t_model, flat[:, i]) for i in range(flat.shape[1])], -1)
    return out.reshape((count,) + series.shape[1:])


def resample_nearest(values: np.ndarray, model_fps: float, scene_fps: float, count: int) -> np.ndarray:
    """Values [T, ...] at model frames 1..T → the nearest model frame for scene frames 1..count."""
    idx = np.rint(np.arange(1, count + 1) * model_fps / scene_fps).astype(int) - 1
    return values[np.clip(idx, 0, len(values) - 1)]


# -- reports on the past ---------------------------------------------------------------------------------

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
