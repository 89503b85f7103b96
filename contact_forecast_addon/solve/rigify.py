"""Rigify generated rigs: the past is read from the DEF- bones, the forecast is keyed on the FK controls.

A generated rig's deform bones follow its controls through MCH-, ORG- and tweak bones and their
constraints, so keying them does nothing. Instead:

1. the forecast is solved on the DEF- bones as on any rig, in the hierarchy of the metarig they came
   from (a thigh hangs from the pelvis, an upper arm from its shoulder), each bone carried rigidly
   with its parent as it was posed at the last observed frame (`logical_rig`, `solve.bones.plain_basis`);
2. every driven control carries one bone rigidly (its *tracker*: the ORG- bone it copies in FK, or a
   tweak bone), and that bone must move as the DEF- bone it coincides with (`tracker_targets`);
3. the controls' parents are MCH- bones whose pose depends on other controls (the torso, hips and
   chest mix into the spine, the neck and head follow the torso), so the local transforms are found
   by evaluating the rig: per frame, a few steps that correct each control by its tracker's error,
   through a parent predicted to move with the controls that carry it, along the hierarchy and the
   MCH- bones' copy constraints (`carry_weights`, `control_step`); exact after one step where the
   prediction is (`drive_controls`).

The limbs' IK/FK switches are set to FK over the forecast; hips, chest and the two middle spine FK
controls keep their last local transform, so the torso alone carries the pivot of the spine.
Names are those Rigify (4.2-5.0) gives a rig generated from its human metarig.
No bpy import: bpy objects are passed in.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ForecastError
from ..rig.arrays import RigArrays
from ..rig.rotations import axis_angle_matrix, matrix_to_quaternion, nearest_rotation

# IK_FK on a limb's parent control: the IK chain's Copy Transforms influence is 1 - IK_FK, so 1 is FK.
FK = 1.0
SWITCH = "IK_FK"
SWITCH_BONES = ("thigh_parent", "upper_arm_parent")

# (control, the bone it carries rigidly, the DEF- bone that bone coincides with, may be translated).
# The torso carries the spine's pivot (spine2's head, through MCH-pivot); the hips' FK bone the
# pelvis; spine_fk.003 the chest bone, with the shoulders on it; the neck the neck's tweak.
SPINE = (
    ("torso", "ORG-spine.002", "DEF-spine.002", True),
    ("spine_fk", "ORG-spine", "DEF-spine", True),
    ("spine_fk.003", "ORG-spine.003", "DEF-spine.003", False),
    ("neck", "tweak_spine.004", "DEF-spine.004", False),
    ("head", "ORG-spine.006", "DEF-spine.006", False),
)
LIMB = (
    ("shoulder", "ORG-shoulder", "DEF-shoulder"),
    ("upper_arm_fk", "ORG-upper_arm", "DEF-upper_arm"),
    ("forearm_fk", "ORG-forearm", "DEF-forearm"),
    ("hand_fk", "ORG-hand", "DEF-hand"),
    ("thigh_fk", "ORG-thigh", "DEF-thigh"),
    ("shin_fk", "ORG-shin", "DEF-shin"),
    ("foot_fk", "ORG-foot", "DEF-foot"),
    ("toe_fk", "ORG-toe", "DEF-toe"),
)
HELD = ("hips", "chest", "spine_fk.001", "spine_fk.002")

MAX_STEPS = 12              # evaluations per frame after the first
TOLERANCE = 2e-5            # per unit of rig size (position) and radians (angle): converged
ACCEPTED = (2e-3, np.radians(0.5))   # the worst residual a forecast may keep (× rig size, radians)


def _entries() -> list[tuple[str, str, str, bool]]:
    out = list(SPINE)
    for side in ("L", "R"):
        out += [(f"{c}.{side}", f"{t}.{side}", f"{d}.{side}", False) for c, t, d in LIMB]
    return out


@dataclass
class RigifyControls:
    """The controls a forecast keys on one generated rig (bone indices) and how they are solved."""
    driven: list                # controls solved per frame, parents before children
    trackers: list              # per driven control: the bone it carries
    follows: list               # per driven control: the DEF- bone its tracker moves with
    translated: np.ndarray      # [C] bool: the control's location is solved too (else it keeps its own)
    rest_relative: np.ndarray   # [C, 4, 4] rest[parent]⁻¹ @ rest[control]
    held: list                  # controls that keep their last local transform
    switches: list              # (bone name, property name) of the IK/FK switches
    size: float                 # the rig's rest extent (armature units): scales the tolerances

    @property
    def bones(self) -> list:
        """Every control whose transform is keyed: the driven ones, then the held ones."""
        return self.driven + self.held


def rigify_controls(obj, rig: RigArrays) -> RigifyControls:
    """The FK controls of a generated Rigify rig `obj`; ForecastError naming what is missing."""
    index = {n: i for i, n in enumerate(rig.names)}
    entries = _entries()
    switches = [(f"{b}.{side}", SWITCH) for side in ("L", "R") for b in SWITCH_BONES]
    wanted = [n for e in entries for n in e[:3]] + list(HELD) + [b for b, _ in switches]
    missing = sorted({n for n in wanted if n not in index}, key=wanted.index)
    if missing:
        raise ForecastError(
            f"Armature {obj.name!r} looks like a Rigify generated rig (its DEF- bones), but it lacks the bones "
            f"Contact Forecast drives it through: {', '.join(repr(n) for n in missing[:8])}"
            f"{' …' if len(missing) > 8 else ''}. Generate it from Rigify's human metarig (with its FK "
            f"limbs), or choose a joint map for a rig without constraints")
    no_switch = [f'{b}["{p}"]' for b, p in switches if p not in obj.pose.bones[b].keys()]
    if no_switch:
        raise ForecastError(f"Armature {obj.name!r}: the Rigify IK/FK switches {', '.join(no_switch)} are missing, "
                            f"so its limbs cannot be switched to FK: regenerate the rig with Rigify")
    ad = obj.animation_data
    paths = {f'pose.bones["{b}"]["{p}"]' for b, p in switches}
    driven_switches = [d.data_path for d in (ad.drivers if ad else ()) if not d.mute and d.data_path in paths]
    if driven_switches:
        raise ForecastError(f"Armature {obj.name!r}: the IK/FK switches {', '.join(driven_switches)} are set by "
                            f"drivers, so the forecast cannot switch the limbs to FK: remove or mute the drivers")
    order = sorted(range(len(entries)), key=lambda e: len(rig.ancestors(index[entries[e][0]])))
    entries = [entries[e] for e in order]
    driven = [index[c] for c, _, _, _ in entries]
    heads = rig.rest[:, :3, 3]
    return RigifyControls(
        driven=driven, trackers=[index[t] for _, t, _, _ in entries], follows=[index[d] for _, _, d, _ in entries],
        translated=np.array([m for _, _, _, m in entries]),
        rest_relative=np.stack([rig.rest_relative(b) for b in driven]), held=[index[n] for n in HELD],
        switches=switches, size=float(np.ptp(heads, axis=0).max()) or 1.0)


def logical_rig(rig: RigArrays) -> RigArrays:
    """The rig with each DEF- bone parented as in its metarig: to the DEF- bone of the nearest ORG- bone
    above it that is not its own (a generated rig parents DEF-thigh.L to ORG-spine, DEF-shoulder.L
    to ORG-shoulder.L); DEF- bones that hang from DEF- bones keep their parent. The pose is solved
    in this hierarchy; the rig's own is only evaluated."""
    index = {n: i for i, n in enumerate(rig.names)}
    parents, connected = rig.parents.copy(), rig.connected.copy()
    for b, name in enumerate(rig.names):
        if not name.startswith("DEF-"):
            continue
        p = int(rig.parents[b])
        while p >= 0 and not rig.names[p].startswith("DEF-"):
            above = rig.names[p]
            if above.startswith("ORG-") and above[4:] != name[4:] and "DEF-" + above[4:] in index:
                p = index["DEF-" + above[4:]]
                break
            p = int(rig.parents[p])
        if p != rig.parents[b]:
            parents[b], connected[b] = p, False
    return RigArrays(names=rig.names, parents=parents, rest=rig.rest, connected=connected, real=rig.real)


def tracker_targets(controls: RigifyControls, desired: np.ndarray, last_pose: np.ndarray) -> np.ndarray:
    """Where each tracker must be at each forecast frame [K, C, 4, 4]: moved from its last pose as its
    DEF- bone moves from its last pose to `desired` [K, B, 4, 4] (all armature space)."""
    d, t = controls.follows, controls.trackers
    return desired[:, d] @ np.linalg.inv(last_pose[d]) @ last_pose[t]


def _rigid(m: np.ndarray) -> np.ndarray:
    out = np.array(m, np.float64)
    out[..., :3, :3] = nearest_rotation(out[..., :3, :3])
    out[..., 3, :] = (0.0, 0.0, 0.0, 1.0)
    return out


def carry_weights(obj, evaluated_obj, rig: RigArrays, controls: RigifyControls) -> tuple[np.ndarray, np.ndarray]:
    """How each driven control's parent moves when the driven controls move: weights [C, C] over the
    driven controls for its rotation and for its head. From the rig's hierarchy and the world-space
    Copy Rotation / Location / Transforms constraints on the way up, at their evaluated influence
    (the MCH- bones that mix the torso into the neck, or the shoulder into the arm). Only a
    prediction: what the rig does is evaluated."""
    driven = {b: i for i, b in enumerate(controls.driven)}
    index = {n: i for i, n in enumerate(rig.names)}
    pbs = evaluated_obj.pose.bones
    memo: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    none = np.zeros(len(driven))

    def motion(b: int) -> tuple[np.ndarray, np.ndarray]:
        if b < 0:
            return none, none
        if b in driven:
            one = none.copy()
            one[driven[b]] = 1.0
            return one, one
        if b not in memo:
            memo[b] = none, none                            # a dependency cycle carries nothing
            rot, loc = motion(int(rig.parents[b]))
            for con in pbs[rig.names[b]].constraints:
                w = float(con.influence) if con.enabled else 0.0
                follows_rotation = con.type in ('COPY_ROTATION', 'COPY_TRANSFORMS')
                follows_location = con.type in ('COPY_LOCATION', 'COPY_TRANSFORMS')
                target = getattr(con, "target", None)
                if (w <= 0 or not (follows_rotation or follows_location) or target is None
                        or target.name != obj.name or con.subtarget not in index
                        or (con.owner_space, con.target_space) != ('WORLD', 'WORLD')):
                    continue
                t_rot, t_loc = motion(index[con.subtarget])
                if follows_rotation:
                    rot = (1 - w) * rot + w * t_rot
                if follows_location:
                    loc = (1 - w) * loc + w * t_loc
            memo[b] = rot, loc
        return memo[b]

    carried = [motion(int(rig.parents[c])) for c in controls.driven]
    return np.stack([r for r, _ in carried]), np.stack([h for _, h in carried])


def _rotation_vectors(r: np.ndarray) -> np.ndarray:
    """Rotation matrices [..., 3, 3] → rotation vectors [..., 3] (axis × angle, angle in [0, π])."""
    q = matrix_to_quaternion(r)
    q = np.where(q[..., :1] < 0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    return 2 * np.arctan2(s, q[..., :1]) * q[..., 1:] / np.maximum(s, 1e-12)


def control_step(controls: RigifyControls, parents: np.ndarray, carry: tuple[np.ndarray, np.ndarray],
                 targets: np.ndarray, evaluated: np.ndarray, basis: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step: the controls' local basis that brings each tracker to its target.

    targets [C, 4, 4]: the trackers' wanted poses; evaluated [B, 4, 4]: every bone's pose with the
    controls at `basis` [C, 4, 4] (armature space, as the rig evaluated it); parents [B]: the rig's
    own parents; carry: `carry_weights`. Each control moves by its tracker's error; its parent is
    predicted to move with the controls that carry it (exact for plain chains, corrected by the next
    step where the prediction is not). Scale, and the location of controls not translated, stay as
    in `basis`. Returns (new basis [C, 4, 4], the trackers' position errors [C] (0 for controls not
    translated) and angle errors [C] (radians) at `evaluated`).
    """
    now, want = _rigid(evaluated[controls.trackers]), _rigid(targets)
    # A control that only turns turns about its head, where its tracker's head is: where that lands
    # is its parents' business (and the bone lengths'), so only its orientation is corrected.
    fixed = ~controls.translated
    want[fixed, :3, 3] = now[fixed, :3, 3]
    correction = want @ np.linalg.inv(now)                                 # [C, 4, 4] rigid
    position_error = np.linalg.norm(want[:, :3, 3] - now[:, :3, 3], axis=-1)
    turn = np.einsum("cij,ckj->cik", want[:, :3, :3], now[:, :3, :3])
    angle_error = np.arccos(np.clip((np.trace(turn, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0))
    new_pose = correction @ evaluated[controls.driven]
    p = parents[controls.driven]
    parent_pose = np.where((p >= 0)[:, None, None], evaluated[np.maximum(p, 0)], np.eye(4))
    rot_w, loc_w = carry
    spin_vector = np.einsum("ca,ai->ci", rot_w, _rotation_vectors(correction[:, :3, :3]))
    spin = axis_angle_matrix(spin_vector, np.linalg.norm(spin_vector, axis=-1))
    head = parent_pose[:, :3, 3]
    moved = np.einsum("aij,cj->cai", correction[:, :3, :3], head) + correction[None, :, :3, 3] - head[:, None]
    parent_pose[:, :3, :3] = spin @ parent_pose[:, :3, :3]
    parent_pose[:, :3, 3] = head + np.einsum("ca,cai->ci", loc_w, moved)
    local = np.linalg.solve(parent_pose @ controls.rest_relative, new_pose)
    scale = np.linalg.norm(basis[:, :3, :3], axis=1)                        # [C, 3] column lengths
    out = np.array(basis, np.float64)
    out[:, :3, :3] = nearest_rotation(local[:, :3, :3]) * scale[:, None, :]
    out[controls.translated, :3, 3] = local[controls.translated, :3, 3]
    return out, position_error, angle_error


# -- on the rig (bpy objects passed in) ---------------------------------------------------------------

def _write_basis(pose_bones, names, basis) -> None:
    from mathutils import Matrix

    for name, m in zip(names, basis):
        pose_bones[name].matrix_basis = Matrix(m.tolist())


def drive_controls(context, obj, rig: RigArrays, controls: RigifyControls, targets: np.ndarray,
                   last_basis: np.ndarray, frame: float, frames: np.ndarray) -> tuple[np.ndarray, list]:
    """Local basis [K, len(controls.bones), 4, 4] of the controls at scene frames `frames` [K] that
    bring the trackers to `targets` [K, C, 4, 4] with the limbs in FK, evaluating the rig at each frame
    (the user's other animation included); and the switches' values at the last observed `frame`.
    last_basis [B, 4, 4]: every bone's local basis at `frame` (held controls keep theirs, driven ones
    start from theirs). The rig's pose, properties and the scene's frame are left as they were."""
    from ..read.past import matrices, set_frame

    scene, view_layer = context.scene, context.view_layer
    depsgraph = context.evaluated_depsgraph_get()
    pbs = obj.pose.bones
    names = [rig.names[b] for b in controls.driven]
    held_names = [rig.names[b] for b in controls.held]
    channels = ("location", "rotation_quaternion", "rotation_euler", "rotation_axis_angle", "scale")
    saved = [(pbs[n], [tuple(getattr(pbs[n], c)) for c in channels]) for n in names + held_names]
    saved_switches = [(pbs[b], p, pbs[b][p]) for b, p in controls.switches]
    frame_before, subframe_before = scene.frame_current, scene.frame_subframe
    basis = np.array(last_basis[controls.driven], np.float64)
    held = np.array(last_basis[controls.held], np.float64)
    out = np.empty((len(frames), len(controls.bones), 4, 4))
    worst = np.zeros((2, len(names)))
    tolerance = np.array([TOLERANCE * controls.size, TOLERANCE])
    try:
        set_frame(scene, frame)
        at_frame = [float(pbs[b][p]) for b, p in controls.switches]
        carry = None
        for k, f in enumerate(frames):
            set_frame(scene, float(f))
            for b, p in controls.switches:
                pbs[b][p] = FK
            _write_basis(pbs, held_names, held)
            for step in range(MAX_STEPS + 1):
                _write_basis(pbs, names, basis)
                obj.update_tag()            # the switches are ID properties: re-run the drivers that read them
                view_layer.update()
                evaluated_obj = obj.evaluated_get(depsgraph)
                evaluated = rig.extend_pose(matrices(evaluated_obj.pose.bones, "matrix", rig.real_count))
                if carry is None:           # in FK, as the constraints' influences are now
                    carry = carry_weights(obj, evaluated_obj, rig, controls)
                new, position_error, angle_error = control_step(controls, rig.parents, carry, targets[k],
                                                                evaluated, basis)
                errors = np.stack([position_error, angle_error])
                if (errors.max(axis=1) <= tolerance).all() or step == MAX_STEPS:
                    break
                basis = new
            worst = np.maximum(worst, errors)
            out[k, :len(names)], out[k, len(names):] = basis, held
    finally:
        for pb, values in saved:
            for channel, value in zip(channels, values):
                setattr(pb, channel, value)
        for pb, p, value in saved_switches:
            pb[p] = value
        obj.update_tag()
        scene.frame_set(frame_before, subframe=subframe_before)
    accepted = np.array([ACCEPTED[0] * controls.size, ACCEPTED[1]])[:, None]
    if (worst > accepted).any():
        c = int(np.argmax((worst / accepted).max(axis=0)))
        raise ForecastError(
            f"Armature {obj.name!r}: the Rigify control {names[c]!r} could not move "
            f"{rig.names[controls.trackers[c]]!r} where the forecast needs it (off by "
            f"{worst[0, c]:.3g} units, {np.degrees(worst[1, c]):.2g}°): its rig does not follow its FK "
            f"controls as a generated Rigify rig does (a changed constraint or driver?)")
    return out, at_frame
