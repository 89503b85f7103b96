"""The contact cleanup (numpy only, armature space): feet and hands pinned to their predicted contact
points by two-bone IK, and feet raised onto the scene where the rig's leg lengths would put them below it
(how far: model/ground.py)."""
from __future__ import annotations

import numpy as np

from ..rig.rotations import normalize, rotation_between
from .bones import DrivePlan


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
