"""The forecast solved into the rig's bones: the predicted joints eased out of the past and resampled to
the scene's frames, bone rotations solved, feet and hands pinned to their contacts, feet lifted onto the
scene; on a Rigify rig, solved on its DEF- bones and driven through its FK controls."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...model.ground import ground_lift
from ..errors import ForecastError
from ..rig.frame_rate import resample_forecast, resample_nearest
from . import bones, rigify
from .contact_modes import foot_surface, limb_pins
from .contacts import apply_contact_ik, contact_pins


@dataclass
class BoneKeys:
    """What a forecast writes: the local basis [K, N, 4, 4] of `bones` (indices) at each keyed frame,
    the bones whose location is keyed even where the user's action keys none, and custom properties
    (bone name, property, values [K], value at the last observed frame)."""
    bones: list
    basis: np.ndarray
    located: set
    properties: list = field(default_factory=list)


def lift_feet(plan, rots, pose, future_world, to_armature, ground_points, mpu):
    """Raise each foot that the solved pose puts below the scene (the rig's leg lengths differ from the
    network's), by IK on its leg; the hands are left alone. ground_points [N, 3] world, scene units;
    to_armature maps world points [K, ..., 3] into the armature's space at each frame."""
    pins = []
    count = len(pose)
    for joint, _, _, end, effector in plan.limbs:
        if end == effector:                                        # a hand: not lifted
            pins.append((np.zeros(count), np.zeros((count, 3))))
            continue
        heads = pose[:, [end, effector]][:, :, :3, 3]              # [K, 2, 3] ankle, toe (armature)
        world = np.einsum("kij,knj->kni", future_world[:, :3, :3], heads) + future_world[:, None, :3, 3]
        lift = ground_lift(world, ground_points, radius=0.2 / mpu, reach=0.25 / mpu)
        target = to_armature(world[:, 1] + lift[:, None] * np.array([0.0, 0.0, 1.0]))
        pins.append(((lift > 0).astype(float), target))
    return apply_contact_ik(plan, rots, pose, pins)


def _limb_pins(settings, joint: int, foot: bool, keyed_m, contacts, scene_m, last_joints):
    """Where the contact cleanup pins one limb (solve/contact_modes.py), world metres, and how far (m) a
    contact point may move in a run before a new pin starts: the network's points may move on (a
    hand sliding along a rail), a run found by the limb's own nearness holds one point."""
    mode = settings.feet_contact if foot else settings.hands_contact
    stood_on = np.nan
    if mode == "GROUND":
        last = last_joints[joint][None]
        stood_on = foot_surface(last, scene_m)[0]
        if not np.isfinite(stood_on):
            stood_on = float(last[0, 2])                 # nothing sampled beneath it: its own height
    pinned, where = limb_pins(mode, keyed_m[:, joint], contacts[:, joint, 3] > 0.5, contacts[:, joint, :3],
                              scene_m, settings.cleanup_distance, stood_on)
    return pinned, where, 0.05 if mode == "AUTO" else np.inf


def solve_forecast(context, prep, window, joints_units, contact_points_m, model_fps, settings,
                   ground_points=None):
    """The joints to key at each scene frame [K, J, 3] (world, scene units) and the BoneKeys that pose the
    rig there: eased out of the past, resampled, solved, contacts pinned; on a Rigify rig, solved on
    its DEF- bones and driven through its FK controls. With the contact cleanup, feet that would end
    up below `ground_points` (the sampled scene, world, scene units) are raised onto it."""
    plan, state = prep.plan, window.state
    last_pose = plan.rig.extend_pose(state.pose)                          # with the tails the map reads
    # A Rigify rig's DEF- bones are posed by constraints: solve them as if keyed where they are.
    last_basis = (plan.rig.extend_basis(state.basis) if prep.controls is None
                  else bones.plain_basis(plan.rig, last_pose, plan.keyed))
    mpu = window.metres_per_unit
    past_units = window.joints / mpu
    blended = bones.blend_from_past(past_units, joints_units, settings.blend_frames)
    keyed = resample_forecast(past_units[-1], blended, model_fps, prep.scene_fps, prep.count)
    contacts = resample_nearest(contact_points_m, model_fps, prep.scene_fps, prep.count)
    inv_world = np.linalg.inv(window.future_world)                        # [K, 4, 4]

    def to_armature(points):                                              # [K, ..., 3] world → armature
        flat = points.reshape(len(points), -1, 3)
        out = np.einsum("kij,knj->kni", inv_world[:, :3, :3], flat) + inv_world[:, None, :3, 3]
        return out.reshape(points.shape)

    joints_arm = to_armature(keyed)
    joints_last = prep.jmap.joints_from_heads(last_pose[:, :3, 3])
    rots = bones.solve_rotations(plan, last_pose, joints_last, joints_arm)
    basis, pose = bones.compose_pose(plan, last_basis, rots, joints_arm[:, 0])
    if settings.contact_cleanup:
        # distances in armature units (scene units over the object's scale) per metre
        arm_units = 1.0 / (mpu * np.cbrt(abs(np.linalg.det(state.matrix_world[:3, :3]))))
        scene_m = np.zeros((0, 3)) if ground_points is None else np.asarray(ground_points, float) * mpu
        pins = []
        for joint, _, _, end, effector in plan.limbs:
            pinned, where, split = _limb_pins(settings, joint, end != effector, keyed * mpu, contacts, scene_m,
                                              window.joints[-1])
            pins.append(contact_pins(
                pinned, to_armature(where / mpu), ramp=3, split=split * arm_units,
                start=last_pose[effector, :3, 3], near=0.02 * arm_units))
        rots = apply_contact_ik(plan, rots, pose, pins)
        basis, pose = bones.compose_pose(plan, last_basis, rots, joints_arm[:, 0])
        if ground_points is not None and len(ground_points):
            rots = lift_feet(plan, rots, pose, window.future_world, to_armature, ground_points, mpu)
            basis, pose = bones.compose_pose(plan, last_basis, rots, joints_arm[:, 0])
    if not np.isfinite(basis[:, plan.keyed]).all():
        raise ForecastError(f"The forecast of armature {prep.obj.name!r} could not be solved into bone "
                            f"rotations (non-finite values): check the rig's scale and rest pose")
    if prep.controls is None:
        real = [b for b in plan.keyed if b < plan.rig.real_count]
        return keyed, BoneKeys(real, basis[:, real], {plan.location_bone})
    controls = prep.controls
    targets = rigify.tracker_targets(controls, pose, last_pose)
    frames = prep.frame + np.arange(1, prep.count + 1, dtype=np.float64)
    control_basis, switches = rigify.drive_controls(context, prep.obj, prep.rig, controls, targets,
                                                    prep.rig.extend_basis(state.basis),
                                                    prep.frame, frames)
    located = {b for b, moved in zip(controls.driven, controls.translated) if moved}
    properties = [(bone, prop, np.full(len(frames), rigify.FK), value)
                  for (bone, prop), value in zip(controls.switches, switches)]
    return keyed, BoneKeys(controls.bones, control_basis, located, properties)
