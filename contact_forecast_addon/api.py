"""The Python API the operators wrap: forecast a rig's next seconds and key them, Clear, Apply.

Reachable from scripts without knowing the extension's repository module name::

    import contact_forecast                      # registered by the add-on while it is enabled
    result = contact_forecast.forecast(bpy.context, bpy.data.objects["Rig"],
                                       settings=contact_forecast.ForecastSettings(frames=30))
    print(result.timings, result.warnings)

Every bad input raises ForecastError before anything in the file is changed.
"""
from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from . import (contact_empties, contact_preview, joint_maps, keying, ownership, retarget, rig_read, rigify,
               rotations, scene_sampling, status)
from .errors import ForecastError

__all__ = ["ForecastSettings", "ForecastResult", "ForecastError", "forecast", "key_prediction",
           "clear", "apply", "has_forecast", "resolve_joint_map", "describe_joint_map", "load_forecaster",
           "checkpoint_info"]

AUTO = "AUTO"


@dataclass
class ForecastSettings:
    """Everything a forecast can be told; the defaults are the panel's defaults."""
    joint_map: str = AUTO               # "AUTO", a preset id (joint_maps.presets()), or a JSON file path
    contact_distance: float = 0.0       # metres: a joint this close to a scene point is in contact; 0 = the checkpoint's
    frames: int = 0                     # forecast frames to key (model frames, 30 fps); 0 = all of them
    contact_cleanup: bool = True        # pin feet and hands flagged in contact to their contact points
    blend_frames: int = 8               # model frames over which the forecast eases out of the last pose
    device: str = ""                    # "auto", "cpu", "cuda", "mps"; "" = the preferences' choice
    contact_weights: str = ""           # checkpoint files; "" = the preferences' files, else the shipped ones
    motion_weights: str = ""
    include_collection: str = ""        # sample only this collection's objects (name; "" = the whole scene)
    exclude_collection: str = ""        # never sample this collection's objects
    seed: int = 0
    contact_empties: bool = True        # an empty per joint in contact, keyed at its contact points
    contact_preview: bool = True        # the sampled scene points, coloured by the contact maps per frame
    preview_joint: str = ""             # the model joint whose contact map the preview shows; "" = the maximum

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class ForecastResult:
    """One forecast on one rig. Positions are world space in scene units (metres / unit scale)."""
    armature: str
    action: str                     # the forecast action now shown on the rig
    frame: int                      # the last observed frame; keys start after it
    frames: np.ndarray              # [K] scene frames keyed
    joints: np.ndarray              # [K, J, 3] the joints the rig was keyed to (eased out of the past)
    network_joints: np.ndarray      # [T, J, 3] the network's joints at its own 30 fps
    contact_points: np.ndarray      # [T, J, 4] x, y, z, flag (1 = in contact)
    contact_maps: np.ndarray        # [T, J, N]
    scene_points: np.ndarray        # [N, 3]
    past_joints: np.ndarray         # [P, J, 3] the past window read from the rig (30 fps)
    joint_map: str
    timings: dict = field(default_factory=dict)     # seconds per step
    warnings: list = field(default_factory=list)
    contact_empties: list = field(default_factory=list)   # names of the contact-point empties
    preview: str = ""               # name of the contact-map preview object ("" when none was made)

    @property
    def contacts_found(self) -> int:
        """Forecast frames × joints flagged in contact."""
        return int(np.sum(self.contact_points[..., 3] > 0.5))


# -- inputs -------------------------------------------------------------------------------------------------

def _armature(context, armature):
    import bpy

    if isinstance(armature, str):
        obj = bpy.data.objects.get(armature)
        if obj is None:
            raise ForecastError(f"There is no object named {armature!r}: choose an armature")
    else:
        obj = armature
    if obj is None:
        raise ForecastError("No armature chosen: select the character's armature (or set it in the Forecast panel)")
    if obj.type != 'ARMATURE':
        raise ForecastError(f"{obj.name!r} is a {obj.type.lower()} object, not an armature: choose the "
                            f"character's armature")
    if obj.library is not None:
        raise ForecastError(f"Armature {obj.name!r} is linked from {obj.library.filepath}: make a library "
                            f"override of it first, so its animation can be edited")
    if obj.mode == 'EDIT':
        raise ForecastError(f"Armature {obj.name!r} is in Edit Mode: switch to Object or Pose Mode")
    if not len(obj.data.bones):
        raise ForecastError(f"Armature {obj.name!r} has no bones")
    return obj


def _collection(name: str, what: str):
    import bpy

    if not name:
        return None
    coll = bpy.data.collections.get(name)
    if coll is None:
        raise ForecastError(f"There is no collection named {name!r} (the {what} collection): choose another")
    return coll


def _preferences(context):
    from . import ADDON_PACKAGE

    addon = context.preferences.addons.get(ADDON_PACKAGE)
    return None if addon is None else addon.preferences


def resolve_joint_map(obj, choice: str = AUTO, rig=None) -> joint_maps.ResolvedJointMap:
    """The joint map of `obj` for a choice ("AUTO", a preset id or a JSON path), checked on its rest pose."""
    rig = rig if rig is not None else rig_read.rig_arrays(obj)
    desc = rig_read.rig_description(rig)
    name = repr(obj.name)
    if not choice or choice == AUTO:
        spec, found = joint_maps.detect_joint_map(desc)
        if len(found) < 10:
            raise ForecastError(
                f"Armature {name}: its bone names match no joint map preset (best: {spec.name}, "
                f"{len(found)} of 22 joints). Choose a joint map file (JSON) that names its bones; "
                f"the presets are {', '.join(s.name for s in joint_maps.presets())}")
    elif choice == "FILE":
        raise ForecastError("Choose the joint map file (JSON) in the Forecast panel, or another joint map")
    elif choice.lower().endswith(".json") or os.sep in choice or "/" in choice:
        import bpy

        spec = joint_maps.read_joint_map_file(bpy.path.abspath(choice))
    else:
        spec = joint_maps.preset(choice)
    resolved = joint_maps.resolve_joint_map(spec, desc, f"armature {name}")
    resolved.warnings.extend(joint_maps.validate_rest_pose(resolved, desc, f"armature {name}"))
    return resolved


_MAP_DESCRIPTIONS: dict = {}


def describe_joint_map(obj, choice: str = AUTO) -> tuple[bool, str]:
    """(usable, one line) about the joint map `choice` gives `obj`, for the panel (cached per rig)."""
    if obj is None or obj.type != 'ARMATURE':
        return False, "Choose an armature"
    key = (obj.name, hash(tuple(b.name for b in obj.data.bones)), choice)
    if key not in _MAP_DESCRIPTIONS:
        try:
            m = resolve_joint_map(obj, choice)
        except ForecastError as e:
            _MAP_DESCRIPTIONS[key] = (False, str(e))
        else:
            extra = f", {len(m.interpolated)} interpolated" if m.interpolated else ""
            _MAP_DESCRIPTIONS[key] = (True, f"{m.spec.name}: {len(m.bones)} joints mapped{extra}")
        if len(_MAP_DESCRIPTIONS) > 64:
            _MAP_DESCRIPTIONS.pop(next(iter(_MAP_DESCRIPTIONS)))
    return _MAP_DESCRIPTIONS[key]


# -- the model -------------------------------------------------------------------------------------------------

_FORECASTERS: dict = {}
_FAILURES: dict = {}


def _weights_paths(context, settings: ForecastSettings) -> tuple[str | None, str | None, str]:
    import bpy

    prefs = _preferences(context)
    contact = settings.contact_weights or (prefs.contact_weights if prefs else "")
    motion = settings.motion_weights or (prefs.motion_weights if prefs else "")
    device = settings.device or (prefs.device.lower() if prefs else "auto")
    contact = bpy.path.abspath(contact) if contact else None
    motion = bpy.path.abspath(motion) if motion else None
    return contact, motion, device


def load_forecaster(context, settings: ForecastSettings | None = None):
    """The two-stage Forecaster the settings name (cached while its files are unchanged)."""
    settings = settings or ForecastSettings()
    if not status.torch_available():
        raise ForecastError(status.torch_missing_message())
    problem = status.torch_version_problem()
    if problem:
        raise ForecastError(problem)
    contact, motion, device = _weights_paths(context, settings)

    def stamp(path):
        try:
            st = os.stat(path)
            return (path, st.st_mtime_ns, st.st_size)
        except (OSError, TypeError):
            return (path, None, None)

    key = (stamp(contact), stamp(motion), device, settings.seed)
    if key in _FORECASTERS:
        return _FORECASTERS[key]
    if key in _FAILURES:                    # the panel asks on every redraw: do not re-read a bad file
        raise ForecastError(_FAILURES[key])
    try:
        forecaster = _load_forecaster(contact, motion, device, settings.seed)
    except ForecastError as e:
        _FAILURES.clear()
        _FAILURES[key] = str(e)
        raise
    _FORECASTERS.clear()            # one model in memory at a time
    _FORECASTERS[key] = forecaster
    return forecaster


def _load_forecaster(contact, motion, device, seed):
    from ..model.checkpoint import CheckpointError
    from ..model.forecaster import DEFAULT_MOTION_WEIGHTS, Forecaster

    if motion is None and not DEFAULT_MOTION_WEIGHTS.exists():
        raise ForecastError(
            "This build of Contact Forecast has no trained weights yet (model/weights/motion_lite.safetensors "
            "is missing): choose Motion and Contact weights files in Preferences › Add-ons › Contact Forecast")
    try:
        return Forecaster.from_files(contact, motion, device=device, seed=seed, skeleton="smplx22")
    except CheckpointError as e:
        raise ForecastError(f"The forecast weights cannot be used: {e}. Choose other weights files in "
                            f"Preferences › Add-ons › Contact Forecast") from None
    except ValueError as e:
        raise ForecastError(f"{e}: choose another device in Preferences › Add-ons › Contact Forecast") from None


def checkpoint_info(context, settings: ForecastSettings | None = None) -> dict | None:
    """P, T, fps, σ, radius, N and the contact distance of the motion checkpoint the settings name
    (None when the file is missing or unreadable); for the panel. Reads the file's header only:
    no torch, no network built."""
    from ..model.checkpoint import DEFAULT_MOTION_WEIGHTS, CheckpointError, read_meta

    _, motion, _ = _weights_paths(context, settings or ForecastSettings())
    try:
        m = read_meta(motion or DEFAULT_MOTION_WEIGHTS)
    except CheckpointError:
        return None
    return {"past": m.past, "future": m.future, "fps": m.fps, "sigma": m.sigma, "radius": m.radius,
            "num_points": m.num_points, "contact_distance": m.contact_distance}


# -- forecast -----------------------------------------------------------------------------------------------------

@dataclass
class _Prepared:
    obj: object
    rig: retarget.RigArrays
    jmap: joint_maps.ResolvedJointMap
    plan: retarget.DrivePlan         # solved on plan.rig: the rig, or a Rigify rig's DEF- bones as in its metarig
    controls: rigify.RigifyControls | None   # a Rigify rig's FK controls, which are keyed instead
    frame: int
    scene_fps: float
    count: int
    warnings: list
    timings: dict


@dataclass
class _Keys:
    """What a forecast writes: the local basis [K, N, 4, 4] of `bones` (indices) at each keyed frame,
    the bones whose location is keyed even where the user's action keys none, and custom properties
    (bone name, property, values [K], value at the last observed frame)."""
    bones: list
    basis: np.ndarray
    located: set
    properties: list = field(default_factory=list)


def _prepare(context, armature, frame, settings: ForecastSettings, frames: int, model_fps: float) -> _Prepared:
    obj = _armature(context, armature)
    t0 = time.perf_counter()
    rig = rig_read.rig_arrays(obj)
    jmap = resolve_joint_map(obj, settings.joint_map, rig)
    controls = None
    if jmap.spec.rigify:
        controls = rigify.rigify_controls(obj, rig)
        plan = retarget.build_drive_plan(jmap, rigify.logical_rig(rig), f"armature {obj.name!r}")
        rig_read.check_bones_can_be_keyed(obj, rig, controls.bones, jmap, inheritance=False)
    else:
        plan = retarget.build_drive_plan(jmap, rig, f"armature {obj.name!r}")
        rig_read.check_bones_can_be_keyed(obj, rig, plan.keyed, jmap)
    scene = context.scene
    fps = rig_read.scene_fps(scene)
    frame = scene.frame_current if frame is None else int(frame)
    count = retarget.forecast_frame_count(frames, fps, model_fps)
    return _Prepared(obj, rig, jmap, plan, controls, frame, fps, count, list(jmap.warnings),
                     {"joint_map": time.perf_counter() - t0})


def _read_past(context, prep: _Prepared, past: int, model_fps: float):
    t0 = time.perf_counter()
    window = rig_read.read_past(context, prep.obj, prep.jmap, prep.frame, past, model_fps, prep.count,
                                check_bones=prep.plan.keyed)
    prep.timings["read_past"] = time.perf_counter() - t0
    if window.padded >= past - 1:
        raise ForecastError(
            f"Frame {prep.frame} is at the start of the scene (frame {context.scene.frame_start}), so there is "
            f"no past motion to forecast from: go to a later frame")
    if window.padded:
        prep.warnings.append(
            f"the past window reaches {window.padded} frames (at {model_fps:g} fps) before the scene's first frame "
            f"({context.scene.frame_start}); they were padded with the pose at that frame")
    if retarget.looks_stepped(window.joints):
        prep.warnings.append("the past motion looks stepped (held poses and jumps, as with constant "
                             "interpolation); the forecast expects smooth motion: use Bézier or linear keys")
    height = retarget.body_height(window.joints[-1])
    if not 1.2 <= height <= 2.3:
        prep.warnings.append(
            f"the character measures about {height:.2f} m tall (from its bone lengths, unit scale "
            f"{window.metres_per_unit:g}); the model was trained on people 1.5-1.95 m tall: check the "
            f"armature's scale or Scene › Units › Unit Scale")
    return window


def forecast(context, armature, frame: int | None = None, settings: ForecastSettings | None = None,
             progress=None) -> ForecastResult:
    """Forecast `armature` (object or name) from `frame` (default: the current frame) and key it into a
    forecast action; a forecast already shown on it is replaced. `progress(fraction, text)` is told
    how far it got. Raises ForecastError (nothing changed) on any bad input."""
    settings = settings or ForecastSettings()
    report = progress or (lambda fraction, text: None)
    t_start = time.perf_counter()
    report(0.0, "Loading the model")
    forecaster = load_forecaster(context, settings)
    meta = forecaster.meta
    frames = _frames_to_key(settings, meta.future)
    prep = _prepare(context, armature, frame, settings, frames, meta.fps)
    obj = prep.obj
    if settings.contact_distance < 0:
        raise ForecastError(f"The contact distance must be positive (got {settings.contact_distance:g} m)")
    preview_joint = _preview_joint(settings)
    include = _collection(settings.include_collection, "include")
    exclude = _collection(settings.exclude_collection, "exclude")
    rec = ownership.record_of(obj)
    if rec is not None:
        ownership.show_user_action(obj, rec)
    try:
        report(0.15, "Reading the past")
        window = _read_past(context, prep, meta.past, meta.fps)
        report(0.3, "Sampling the scene")
        mpu = window.metres_per_unit
        root = window.joints[-1, 0] / mpu
        sample = scene_sampling.sample_scene(context, obj, root, meta.radius / mpu, meta.num_points,
                                             seed=settings.seed, include_collection=include,
                                             exclude_collection=exclude)
        scene_sampling.require_scene(sample, obj, context.scene)
        prep.timings["sample_scene"] = sample.seconds
        report(0.45, "Running the networks")
        from ..model.contact import contact_threshold

        distance = settings.contact_distance or meta.contact_distance
        forecaster.eps = contact_threshold(distance, meta.sigma)
        try:
            out = forecaster.forecast(window.joints, sample.points.astype(np.float64) * mpu)
        except ValueError as e:
            raise ForecastError(f"The forecast failed on armature {obj.name!r}: {e}") from None
        prep.timings.update(out.timings)
        prep.warnings.extend(out.warnings)
    except BaseException:
        if rec is not None:
            ownership.show_forecast(obj, rec)
        raise
    report(0.8, "Keying the forecast")
    result = _key(context, prep, window, out.joints / mpu, out.contact_points, meta.fps, settings, rec,
                  ground_points=sample.points)
    result.contact_maps = out.contact_maps
    result.scene_points = sample.points
    result.network_joints = out.joints / mpu
    report(0.9, "Showing the contacts")
    _show_contacts(context, prep, result, settings, meta.fps, mpu, preview_joint)
    result.timings["total"] = time.perf_counter() - t_start
    report(1.0, "Done")
    return result


def key_prediction(context, armature, joints, contact_points=None, frame: int | None = None,
                   settings: ForecastSettings | None = None, fps: float = 30.0, past: int = 30,
                   contact_maps=None, scene_points=None) -> ForecastResult:
    """Key a given prediction on `armature` exactly as a forecast is keyed (no network, no torch):
    joints [T, 22, 3] world space in scene units at `fps`, frames 1..T after `frame`; contact_points
    [T, 22, 4] (x, y, z in scene units, flag) for the contact cleanup and the contact empties;
    contact_maps [T, 22, N] with scene_points [N, 3] (world, scene units) for the contact-map preview."""
    settings = settings or ForecastSettings()
    joints = np.asarray(joints, np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (22, 3):
        raise ForecastError(f"joints have shape {joints.shape}; expected [T, 22, 3]")
    if not np.isfinite(joints).all():
        raise ForecastError("the joints to key contain NaN or infinite values")
    preview_joint = _preview_joint(settings)
    if (contact_maps is None) != (scene_points is None):
        raise ForecastError("contact_maps and scene_points go together: give both or neither")
    if contact_maps is not None:
        contact_maps = np.asarray(contact_maps, np.float32)
        scene_points = np.asarray(scene_points, np.float64).reshape(-1, 3)
        if contact_maps.shape != (len(joints), 22, len(scene_points)):
            raise ForecastError(f"contact_maps have shape {contact_maps.shape}; expected "
                                f"[{len(joints)}, 22, {len(scene_points)}] (frames, joints, scene points)")
    frames = _frames_to_key(settings, len(joints))
    prep = _prepare(context, armature, frame, settings, frames, fps)
    rec = ownership.record_of(prep.obj)
    if rec is not None:
        ownership.show_user_action(prep.obj, rec)
    try:
        window = _read_past(context, prep, past, fps)
    except BaseException:
        if rec is not None:
            ownership.show_forecast(prep.obj, rec)
        raise
    cp = np.zeros(joints.shape[:2] + (4,)) if contact_points is None else np.array(contact_points, np.float64)
    cp[..., :3] *= window.metres_per_unit
    result = _key(context, prep, window, joints, cp, fps, settings, rec)
    result.network_joints = joints
    if contact_maps is not None:
        result.contact_maps, result.scene_points = contact_maps, scene_points
    _show_contacts(context, prep, result, settings, fps, window.metres_per_unit, preview_joint)
    return result


def _preview_joint(settings: ForecastSettings) -> int | None:
    """The model joint the preview shows (None: the maximum over joints); a bad name is a bad input."""
    from ..model.skeleton import SMPLX22

    if not settings.preview_joint:
        return None
    if settings.preview_joint not in SMPLX22.joints:
        raise ForecastError(f"There is no joint {settings.preview_joint!r} to preview the contact map of: "
                            f"choose one of {', '.join(SMPLX22.joints)}, or none for the largest over all joints")
    return SMPLX22.index(settings.preview_joint)


def _show_contacts(context, prep: _Prepared, result: ForecastResult, settings: ForecastSettings,
                   model_fps: float, mpu: float, preview_joint: int | None) -> None:
    """The contact empties and the contact-map preview of a keyed forecast, owned by it (in a
    collection of its own). Anything failing here removes the whole forecast, then raises."""
    from ..model.skeleton import SMPLX22

    obj = prep.obj
    points = result.scene_points
    contacts = retarget.resample_nearest(result.contact_points, model_fps, prep.scene_fps, prep.count)
    make_empties = settings.contact_empties and bool((contacts[..., 3] > 0.5).any())
    make_preview = settings.contact_preview and len(points) > 0 and result.contact_maps.shape[-1] == len(points)
    if not (make_empties or make_preview):
        return
    try:
        collection = ownership.forecast_collection(context, obj)
        if make_empties:
            t0 = time.perf_counter()
            made = contact_empties.create_contact_empties(obj, collection, result.frames, contacts,
                                                          SMPLX22.joints, size=0.06 / mpu)
            ownership.own(obj, *made)
            result.contact_empties = [x.name for x in made if x.id_type == 'OBJECT']
            prep.timings["contact_empties"] = time.perf_counter() - t0
        if make_preview:
            t0 = time.perf_counter()
            values = contact_preview.frame_values(result.contact_maps, preview_joint, model_fps,
                                                  prep.scene_fps, prep.count)
            label = "all joints" if preview_joint is None else SMPLX22.joints[preview_joint]
            made = contact_preview.create_contact_preview(obj, collection, points, result.frames, values,
                                                          radius=0.02 / mpu, label=label)
            ownership.own(obj, *made)
            result.preview = made[0].name
            prep.timings["preview"] = time.perf_counter() - t0
    except BaseException:
        ownership.clear(obj)                # leave no half-made forecast behind
        raise


def _frames_to_key(settings: ForecastSettings, available: int) -> int:
    if settings.frames < 0:
        raise ForecastError(f"The number of frames to key must be positive (got {settings.frames})")
    return min(settings.frames or available, available)


def _key(context, prep: _Prepared, window, joints_units, contact_points_m, model_fps, settings, rec,
         ground_points=None) -> ForecastResult:
    """Solve the rig for the prediction and write it into a new forecast action (replacing `rec`'s)."""
    obj = prep.obj
    try:
        t0 = time.perf_counter()
        keyed, keys = _solve(context, prep, window, joints_units, contact_points_m, model_fps, settings,
                             ground_points)
        prep.timings["retarget"] = time.perf_counter() - t0
    except BaseException:
        if rec is not None:
            ownership.show_forecast(obj, rec)
        raise
    t1 = time.perf_counter()
    if rec is not None:
        ownership.clear(obj)                # a second forecast replaces the first
    key_frames = prep.frame + np.arange(1, prep.count + 1, dtype=np.float64)
    action, bag = ownership.create_forecast_action(obj, prep.frame)
    try:
        channels, user_values = _write_keys(obj, bag, keys, window.state, prep.frame, key_frames)
    except BaseException:
        ownership.clear(obj)                # leave no half-written forecast behind
        raise
    ownership.finish_record(obj, prep.frame + prep.count, channels, user_values)
    prep.timings["keying"] = time.perf_counter() - t1
    mpu = window.metres_per_unit
    return ForecastResult(
        armature=obj.name, action=action.name, frame=prep.frame, frames=key_frames,
        joints=keyed, network_joints=joints_units, contact_points=_contacts_in_units(contact_points_m, mpu),
        contact_maps=np.zeros(contact_points_m.shape[:2] + (0,)), scene_points=np.zeros((0, 3)),
        past_joints=window.joints / mpu, joint_map=prep.jmap.spec.name, timings=prep.timings,
        warnings=prep.warnings)


def _lift_feet(plan, rots, pose, future_world, to_armature, ground_points, mpu):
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
        lift = retarget.ground_lift(world, ground_points, radius=0.2 / mpu, reach=0.25 / mpu)
        target = to_armature(world[:, 1] + lift[:, None] * np.array([0.0, 0.0, 1.0]))
        pins.append(((lift > 0).astype(float), target))
    return retarget.apply_contact_ik(plan, rots, pose, pins)


def _solve(context, prep: _Prepared, window, joints_units, contact_points_m, model_fps, settings,
           ground_points=None):
    """The joints to key at each scene frame [K, J, 3] (world, scene units) and the _Keys that pose the
    rig there: eased out of the past, resampled, solved, contacts pinned; on a Rigify rig, solved on
    its DEF- bones and driven through its FK controls. With the contact cleanup, feet that would end
    up below `ground_points` (the sampled scene, world, scene units) are raised onto it."""
    plan, state = prep.plan, window.state
    # A Rigify rig's DEF- bones are posed by constraints: solve them as if keyed where they are.
    last_basis = state.basis if prep.controls is None else retarget.plain_basis(plan.rig, state.pose, plan.keyed)
    mpu = window.metres_per_unit
    past_units = window.joints / mpu
    blended = retarget.blend_from_past(past_units, joints_units, settings.blend_frames)
    keyed = retarget.resample_forecast(past_units[-1], blended, model_fps, prep.scene_fps, prep.count)
    contacts = retarget.resample_nearest(contact_points_m, model_fps, prep.scene_fps, prep.count)
    inv_world = np.linalg.inv(window.future_world)                        # [K, 4, 4]

    def to_armature(points):                                              # [K, ..., 3] world → armature
        flat = points.reshape(len(points), -1, 3)
        out = np.einsum("kij,knj->kni", inv_world[:, :3, :3], flat) + inv_world[:, None, :3, 3]
        return out.reshape(points.shape)

    joints_arm = to_armature(keyed)
    joints_last = prep.jmap.joints_from_heads(state.pose[:, :3, 3])
    rots = retarget.solve_rotations(plan, state.pose, joints_last, joints_arm)
    basis, pose = retarget.compose_pose(plan, last_basis, rots, joints_arm[:, 0])
    if settings.contact_cleanup:
        # distances in armature units (scene units over the object's scale) per metre
        arm_units = 1.0 / (mpu * np.cbrt(abs(np.linalg.det(state.matrix_world[:3, :3]))))
        points_arm = to_armature(contacts[..., :3] / mpu)
        pins = []
        for joint, _, _, _, effector in plan.limbs:
            pins.append(retarget.contact_pins(
                contacts[:, joint, 3] > 0.5, points_arm[:, joint], ramp=3, split=0.05 * arm_units,
                start=state.pose[effector, :3, 3], near=0.02 * arm_units))
        rots = retarget.apply_contact_ik(plan, rots, pose, pins)
        basis, pose = retarget.compose_pose(plan, last_basis, rots, joints_arm[:, 0])
        if ground_points is not None and len(ground_points):
            rots = _lift_feet(plan, rots, pose, window.future_world, to_armature, ground_points, mpu)
            basis, pose = retarget.compose_pose(plan, last_basis, rots, joints_arm[:, 0])
    if not np.isfinite(basis[:, plan.keyed]).all():
        raise ForecastError(f"The forecast of armature {prep.obj.name!r} could not be solved into bone "
                            f"rotations (non-finite values): check the rig's scale and rest pose")
    if prep.controls is None:
        return keyed, _Keys(plan.keyed, basis[:, plan.keyed], {plan.location_bone})
    controls = prep.controls
    targets = rigify.tracker_targets(controls, pose, state.pose)
    frames = prep.frame + np.arange(1, prep.count + 1, dtype=np.float64)
    control_basis, switches = rigify.drive_controls(context, prep.obj, prep.rig, controls, targets, state.basis,
                                                    prep.frame, frames)
    located = {b for b, moved in zip(controls.driven, controls.translated) if moved}
    properties = [(bone, prop, np.full(len(frames), rigify.FK), value)
                  for (bone, prop), value in zip(controls.switches, switches)]
    return keyed, _Keys(controls.bones, control_basis, located, properties)


def _contacts_in_units(cp, mpu):
    out = np.array(cp, np.float64)
    out[..., :3] /= mpu
    return out


def _write_keys(obj, bag, keys: _Keys, state, frame, key_frames) -> tuple[list, dict]:
    """Key the transform channels of keys.bones and its custom properties. Returns the channels written
    ("path|index") and, for those the user's action does not animate, their value before the forecast."""
    import bpy

    existing = {(fc.data_path, fc.array_index) for fc in bag.fcurves}
    channels, user_values = [], {}

    def key(path, index, group, values, current):
        fc = keying.find_fcurve(bag, path, index)
        if fc is None:
            user_values[f"{path}|{index}"] = float(current)
            fc = keying.ensure_fcurve(bag, path, index, group)
        for mod in list(fc.modifiers):
            fc.modifiers.remove(mod)
        keying.replace_after(fc, frame, key_frames, values, float(current))
        channels.append(f"{path}|{index}")

    for j, b in enumerate(keys.bones):
        pb = obj.pose.bones[obj.data.bones[b].name]
        basis = keys.basis[:, j]
        mode = state.rotation_modes[b]
        r = retarget.rotation_of_basis(basis)
        if mode == 'QUATERNION':
            prev = rotations.normalize(state.quaternion[b])
            values = rotations.continuous_quaternions(rotations.matrix_to_quaternion(r), prev)
            write = [("rotation_quaternion", values, state.quaternion[b])]
        elif mode == 'AXIS_ANGLE':
            q = rotations.matrix_to_quaternion(r)
            values = rotations.continuous_axis_angles(q, state.axis_angle[b])
            write = [("rotation_axis_angle", values, state.axis_angle[b])]
        else:
            values = rotations.continuous_eulers(r, state.euler[b], mode)
            write = [("rotation_euler", values, state.euler[b])]
        loc_path, scale_path = pb.path_from_id("location"), pb.path_from_id("scale")
        if b in keys.located or any((loc_path, i) in existing for i in range(3)):
            write.append(("location", basis[:, :3, 3], state.location[b]))
        if any((scale_path, i) in existing for i in range(3)):
            write.append(("scale", np.broadcast_to(state.scale[b], (len(key_frames), 3)), state.scale[b]))
        for prop, values, current in write:
            path = pb.path_from_id(prop)
            for i in range(values.shape[1]):
                key(path, i, pb.name, values[:, i], current[i])
    for bone, prop, values, current in keys.properties:
        path = f'{obj.pose.bones[bone].path_from_id()}["{bpy.utils.escape_identifier(prop)}"]'
        key(path, 0, bone, values, current)
    return channels, user_values


# -- clear and apply ---------------------------------------------------------------------------------------------

def has_forecast(armature) -> bool:
    return armature is not None and ownership.record_of(armature) is not None


def clear(context, armature) -> None:
    """Remove the forecast shown on `armature` and show the user's own action again."""
    obj = _armature(context, armature)
    if not ownership.clear(obj):
        raise ForecastError(f"Armature {obj.name!r} shows no forecast: there is nothing to clear")


def apply(context, armature, key_step: int = 1) -> int:
    """Write the forecast into the user's own action (a key every `key_step` frames, and on the
    last frame), then clear it. Returns how many keys were written. Creates the user's action when
    the rig had none."""
    import bpy

    obj = _armature(context, armature)
    rec = ownership.record_of(obj)
    if rec is None:
        raise ForecastError(f"Armature {obj.name!r} shows no forecast: there is nothing to apply")
    if key_step < 1:
        raise ForecastError(f"The key step must be 1 or more frames (got {key_step})")
    if rec.forecast_action is None:
        raise ForecastError(f"The forecast action of {obj.name!r} was deleted: forecast again, then apply")
    source = keying.existing_channelbag(obj, rec.forecast_action)
    curves = {}
    for entry in rec.channels:
        path, _, index = entry.rpartition("|")
        fc = keying.find_fcurve(source, path, int(index))
        if fc is None:
            continue
        co = np.empty(2 * len(fc.keyframe_points))
        fc.keyframe_points.foreach_get("co", co)
        x, y = co[0::2], co[1::2]
        pick = (x > rec.frame + 1e-6) & (x <= rec.end + 1e-6)
        pick &= (np.abs((x - rec.frame) % key_step) < 1e-6) | (np.abs(x - rec.end) < 1e-6)
        curves[(path, int(index))] = (x[pick], y[pick], fc.evaluate(rec.frame))
    user = rec.user_action
    ownership.clear(obj)
    if user is None:
        user = bpy.data.actions.new(f"{obj.name}Action")
        keying.assign_action(obj, user)
    bag = keying.channelbag(obj, user)
    written = 0
    for (path, index), (x, y, at_frame) in curves.items():
        group = path.split('"')[1] if path.startswith("pose.bones[") else ""
        fc = keying.ensure_fcurve(bag, path, index, group)
        if len(fc.keyframe_points) == 0:
            kp = fc.keyframe_points.insert(rec.frame, at_frame)
            kp.interpolation = 'BEZIER'
        else:
            keying.cut_after(fc, rec.frame, until=rec.end)
        keying.add_keys(fc, x, y)
        written += len(x)
    return written
