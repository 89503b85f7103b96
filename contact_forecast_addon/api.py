"""The Python API the operators wrap: forecast a rig's next seconds and key them, Clear, Apply.

Reachable from scripts without knowing the extension's repository module name::

    import contact_forecast                      # registered by the add-on while it is enabled
    result = contact_forecast.forecast(bpy.context, bpy.data.objects["Rig"],
                                       settings=contact_forecast.ForecastSettings(frames=30))
    print(result.timings, result.warnings)

Every bad input raises ForecastError before anything in the file is changed. This module is the
pipeline in one page; each step lives in the folder of its stage of the data flow:
read/ (the rig, its past, the scene points) → the networks (environment/weights.py, model/) →
solve/ (joints → bone rotations, contact cleanup) → write/ (keys, empties, preview, Apply).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .blender_data import ownership, user_keys
from .environment.weights import checkpoint_info, load_forecaster
from .errors import ForecastCancelled, ForecastError
from .read import scene_points
from .read.armature import armature_object, collection_named
from .read.joint_map import describe_joint_map, resolve_joint_map
from .read.shot import prepare_shot, read_shot_past
from .settings import AUTO, ForecastSettings, settings_problem
from .write.apply import apply_forecast, objects_sharing_action
from .write.contacts import joined_blocks, preview_joint_index, show_contacts
from .write.keys import key_forecast
from .write.motion_paths import path_bones, restore_motion_paths, show_motion_paths

__all__ = ["ForecastSettings", "ForecastResult", "ForecastError", "ForecastCancelled", "forecast", "forecast_running",
           "forecast_steps", "key_prediction",
           "clear", "clear_orphaned", "has_orphaned", "apply", "sharing_the_action", "has_forecast",
           "resolve_joint_map", "describe_joint_map", "load_forecaster", "checkpoint_info", "AUTO"]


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
    scene_reused: bool = False      # the scene points of the forecast before were reused (scene unchanged)

    @property
    def contacts_found(self) -> int:
        """Forecast frames × joints flagged in contact."""
        return int(np.sum(self.contact_points[..., 3] > 0.5))


def _frames_to_key(settings: ForecastSettings, available: int) -> int:
    """How many frames to key; refuses settings out of their range first (settings.py)."""
    problem = settings_problem(settings)
    if problem:
        raise ForecastError(f"The forecast settings cannot be used: {problem}")
    return min(settings.frames or available, available)


def forecast(context, armature, frame: int | None = None, settings: ForecastSettings | None = None,
             progress=None) -> ForecastResult:
    """Forecast `armature` (object or name) from `frame` (default: the current frame) and key it into a
    forecast action; a forecast already shown on it is replaced. `progress(fraction, text)` is told
    how far it got; when it returns False the forecast stops and raises ForecastCancelled, with nothing
    in the file changed. Raises ForecastError (nothing changed) on any bad input."""
    steps = forecast_steps(context, armature, frame, settings)
    try:
        while True:
            fraction, text = next(steps)
            if progress is not None and progress(fraction, text) is False:
                steps.close()           # runs the steps' own cleanup: the file is as before
                raise ForecastCancelled("The forecast was cancelled; nothing was changed")
    except StopIteration as done:
        if progress is not None:
            progress(1.0, "Done")
        return done.value


def forecast_steps(context, armature, frame: int | None = None, settings: ForecastSettings | None = None):
    """The forecast as a generator of (fraction done, what comes next), returning the ForecastResult:
    a modal operator runs one step per timer event and may close it between steps (Esc). Every step
    before the keying changes nothing in the file, or undoes it when closed; the keying and what
    follows run without a pause. `forecast_running()` is true while one is under way."""
    _RUNNING[0] += 1
    try:
        return (yield from _steps(context, armature, frame, settings))
    finally:
        _RUNNING[0] -= 1


def forecast_running() -> bool:
    """Whether a forecast is under way (a modal Forecast between its steps): Live waits for it."""
    return _RUNNING[0] > 0


_RUNNING = [0]


def _steps(context, armature, frame, settings):
    settings = settings or ForecastSettings()
    t_start = time.perf_counter()
    yield 0.0, "Loading the model"
    forecaster = load_forecaster(context, settings)
    from ..model.contact import contact_threshold  # the model is imported on first use
    from ..model.extend import blocks_for, extend_steps
    meta = forecaster.meta
    total = round(settings.extend_to * meta.fps) if settings.extend else meta.future
    prep = prepare_shot(context, armature, frame, settings.joint_map, _frames_to_key(settings, total), meta.fps)
    obj = prep.obj
    preview_joint = preview_joint_index(settings)
    include = collection_named(settings.include_collection, "include")
    exclude = collection_named(settings.exclude_collection, "exclude")
    yield 0.1, "Reading the past"
    saved = []
    rec, kept = user_keys.show_users_past(obj, saved)
    if kept:
        prep.warnings.append(user_keys.kept_message(obj, kept))
    try:
        window = read_shot_past(context, prep, meta.past, meta.fps)
        blocks = blocks_for(total, meta.future)
        yield 0.25, "Sampling the scene, running the networks" if blocks == 1 else f"Forecasting block 1 of {blocks}"
        mpu = window.metres_per_unit
        samples = []

        def points_near(roots_m):
            """Scene points (metres) around each root (metres): the sampling of each block."""
            sample = scene_points.sample_scene(context, obj, roots_m[0] / mpu, meta.radius / mpu, meta.num_points,
                                               seed=settings.seed, include_collection=include,
                                               exclude_collection=exclude)
            if not samples:
                scene_points.require_scene(sample, obj, context.scene)
                prep.warnings.extend(scene_points.sample_warnings(sample))
            samples.append(sample)
            return sample.points[None].astype(np.float64) * mpu

        forecaster.eps = contact_threshold(settings.contact_distance or meta.contact_distance, meta.sigma)
        steps = extend_steps(forecaster, window.joints[None], points_near, total)
        try:
            while True:
                done, blocks = next(steps)
                yield 0.4 + 0.4 * done / blocks, f"Forecasting block {done + 1} of {blocks}"
        except StopIteration as finished:
            out = finished.value
        except ValueError as e:
            raise ForecastError(f"The forecast failed on armature {obj.name!r}: {e}") from None
        prep.timings["sample_scene"] = sum(sample.seconds for sample in samples)
        prep.timings.update(out.timings)
        prep.timings["blocks"] = list(out.seconds)
        prep.warnings.extend(out.warnings)
        yield 0.8, "Keying the forecast"
    except BaseException:               # an error, or the steps closed (cancelled): the file as it was
        if rec is not None:
            ownership.show_forecast(obj, rec)
        user_keys.take_back(saved)
        raise
    joints = out.joints[0] / mpu
    points, maps = joined_blocks(out.blocks, [s.points for s in samples], meta.future, total)
    result = ForecastResult(**key_forecast(context, prep, window, joints, out.contact_points[0], meta.fps,
                                           settings, rec, ground_points=np.concatenate([s.points for s in samples])))
    result.timings["keys_written"] = time.perf_counter() - t_start      # what follows shows the forecast
    result.contact_maps, result.scene_points, result.network_joints = maps, points, joints
    result.scene_reused = samples[0].reused
    show_contacts(context, prep, result, settings, meta.fps, mpu, preview_joint)
    _show_paths(context, prep, result, settings)
    result.timings["total"] = time.perf_counter() - t_start
    return result


def key_prediction(context, armature, joints, contact_points=None, frame: int | None = None,
                   settings: ForecastSettings | None = None, fps: float = 30.0, past: int = 30,
                   contact_maps=None, scene_points=None) -> ForecastResult:
    """Key a given prediction on `armature` exactly as a forecast is keyed (no network):
    joints [T, 22, 3] world space in scene units at `fps`, frames 1..T after `frame`; contact_points
    [T, 22, 4] (x, y, z in scene units, flag) for the contact cleanup and the contact empties;
    contact_maps [T, 22, N] with scene_points [N, 3] (world, scene units) for the contact-map preview
    and the contact cleanup's scene (its ALWAYS and GROUND modes, and feet raised onto it)."""
    settings = settings or ForecastSettings()
    joints = np.asarray(joints, np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (22, 3):
        raise ForecastError(f"joints have shape {joints.shape}; expected [T, 22, 3]")
    if not np.isfinite(joints).all():
        raise ForecastError("the joints to key contain NaN or infinite values")
    preview_joint = preview_joint_index(settings)
    if (contact_maps is None) != (scene_points is None):
        raise ForecastError("contact_maps and scene_points go together: give both or neither")
    if contact_maps is not None:
        contact_maps = np.asarray(contact_maps, np.float32)
        scene_points = np.asarray(scene_points, np.float64).reshape(-1, 3)
        if contact_maps.shape != (len(joints), 22, len(scene_points)):
            raise ForecastError(f"contact_maps have shape {contact_maps.shape}; expected "
                                f"[{len(joints)}, 22, {len(scene_points)}] (frames, joints, scene points)")
    prep = prepare_shot(context, armature, frame, settings.joint_map, _frames_to_key(settings, len(joints)), fps)
    saved = []
    rec, kept = user_keys.show_users_past(prep.obj, saved)
    if kept:
        prep.warnings.append(user_keys.kept_message(prep.obj, kept))
    try:
        window = read_shot_past(context, prep, past, fps)
    except BaseException:
        if rec is not None:
            ownership.show_forecast(prep.obj, rec)
        user_keys.take_back(saved)
        raise
    cp = np.zeros(joints.shape[:2] + (4,)) if contact_points is None else np.array(contact_points, np.float64)
    cp[..., :3] *= window.metres_per_unit
    result = ForecastResult(**key_forecast(context, prep, window, joints, cp, fps, settings, rec,
                                           ground_points=scene_points))
    result.network_joints = joints
    if contact_maps is not None:
        result.contact_maps, result.scene_points = contact_maps, scene_points
    show_contacts(context, prep, result, settings, fps, window.metres_per_unit, preview_joint)
    _show_paths(context, prep, result, settings)
    return result


def _show_paths(context, prep, result, settings) -> None:
    """Motion paths of the root, feet and hands over the keyed frames (or the user's own back)."""
    if not settings.motion_paths:
        restore_motion_paths(context, prep.obj)
        return
    t0 = time.perf_counter()
    warning = show_motion_paths(context, prep.obj, path_bones(prep.obj, prep.jmap.bones),
                                int(result.frames[0]) - 1, int(result.frames[-1]))
    if warning:
        result.warnings.append(warning)
    result.timings["motion_paths"] = time.perf_counter() - t0


def has_forecast(armature) -> bool:
    return armature is not None and ownership.record_of(armature) is not None


def clear(context, armature) -> str:
    """Remove the forecast shown on `armature` and show the user's own action again, with the keys the
    user set while it was shown moved into that action. Returns what was kept ("" when nothing)."""
    obj = armature_object(armature)
    kept = user_keys.keep_user_keys(obj)
    message = user_keys.kept_message(obj, kept) if kept else ""
    if not ownership.remove_forecast(obj):
        raise ForecastError(f"Armature {obj.name!r} shows no forecast: there is nothing to clear")
    restore_motion_paths(context, obj)
    return message


def clear_orphaned(context) -> int:
    """Remove what forecasts of deleted rigs left behind (actions, empties, previews, collections);
    returns how many data-blocks were removed."""
    return ownership.clear_orphaned_forecasts()


def has_orphaned(context) -> bool:
    """Whether a deleted rig's forecast left anything behind (`clear_orphaned` removes it)."""
    return ownership.has_orphans()


def apply(context, armature, key_step: int = 1) -> int:
    """Write the forecast into the user's own action (a key every `key_step` frames, and on the
    last frame), then clear it. Returns how many keys were written. Creates the user's action when
    the rig had none."""
    written = apply_forecast(armature, key_step)
    restore_motion_paths(context, armature_object(armature))
    return written


def sharing_the_action(context, armature) -> list[str]:
    """The names of the other objects animated by the armature's own action: Apply changes them too."""
    return objects_sharing_action(armature)
