"""The shot a forecast starts from: the armature, its rig arrays and joint map, the plan of which bones
the forecast drives, the frame and frame rates; and the past window read from it, with what it tells."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..errors import ForecastError
from ..rig import joint_maps
from ..rig.arrays import RigArrays
from ..rig.frame_rate import forecast_frame_count
from ..solve import bones, rigify
from . import past as past_reading
from .armature import armature_object, require_evaluated
from .joint_map import resolve_joint_map
from .past_checks import body_height, looks_stepped


@dataclass
class Shot:
    """What a forecast knows of the rig and the scene before it reads the past."""
    obj: object
    rig: RigArrays
    jmap: joint_maps.ResolvedJointMap
    plan: bones.DrivePlan         # solved on plan.rig: the rig, or a Rigify rig's DEF- bones as in its metarig
    controls: rigify.RigifyControls | None   # a Rigify rig's FK controls, which are keyed instead
    frame: int
    scene_fps: float
    count: int
    warnings: list
    timings: dict


def prepare_shot(context, armature, frame, joint_map: str, frames: int, model_fps: float) -> Shot:
    """The Shot of `armature` at `frame` (None: the current frame) keying `frames` model frames."""
    obj = armature_object(armature)
    require_evaluated(context, obj)
    t0 = time.perf_counter()
    rig = past_reading.rig_arrays(obj)
    jmap = resolve_joint_map(obj, joint_map, rig)
    controls = None
    if jmap.spec.rigify:
        controls = rigify.rigify_controls(obj, rig)
        plan = bones.build_drive_plan(jmap, rigify.logical_rig(rig), f"armature {obj.name!r}")
        past_reading.check_bones_can_be_keyed(obj, rig, controls.bones, jmap, inheritance=False)
    else:
        plan = bones.build_drive_plan(jmap, rig, f"armature {obj.name!r}")
        past_reading.check_bones_can_be_keyed(obj, rig, plan.keyed, jmap)
    scene = context.scene
    fps = past_reading.scene_fps(scene)
    frame = scene.frame_current if frame is None else int(frame)
    count = forecast_frame_count(frames, fps, model_fps)
    return Shot(obj, rig, jmap, plan, controls, frame, fps, count, list(jmap.warnings),
                     {"joint_map": time.perf_counter() - t0})


def read_shot_past(context, prep: Shot, past: int, model_fps: float) -> past_reading.PastWindow:
    """The past window of the shot; refuses a frame with no past, warns of padding, stepped keys and scale."""
    t0 = time.perf_counter()
    window = past_reading.read_past(context, prep.obj, prep.jmap, prep.frame, past, model_fps, prep.count,
                                    check_bones=prep.plan.keyed, rig=prep.rig)
    prep.timings["read_past"] = time.perf_counter() - t0
    mirrored = np.linalg.det(window.state.matrix_world[:3, :3]) < 0
    joint_maps.validate_pose(prep.jmap, window.joints, f"armature {prep.obj.name!r} over the past frames", mirrored)
    if window.padded >= past - 1:
        raise ForecastError(
            f"Frame {prep.frame} is at the start of the scene (frame {context.scene.frame_start}), so there is "
            f"no past motion to forecast from: go to a later frame")
    if window.padded:
        prep.warnings.append(
            f"the past window reaches {window.padded} frames (at {model_fps:g} fps) before the scene's first frame "
            f"({context.scene.frame_start}); they were padded with the pose at that frame")
    if looks_stepped(window.joints[window.padded:]):        # the padding holds one pose: not stepped keys
        prep.warnings.append("the past motion looks stepped (held poses and jumps, as with constant "
                             "interpolation); the forecast expects smooth motion: use Bézier or linear keys")
    last = prep.frame + prep.count
    if last > context.scene.frame_end:
        prep.warnings.append(f"the forecast's keys run to frame {last}, past the scene's end frame "
                             f"({context.scene.frame_end}): raise the end frame to see all of it")
    height = body_height(window.joints[-1])
    if not 1.2 <= height <= 2.3:
        prep.warnings.append(
            f"the character measures about {height:.2f} m tall (from its bone lengths, unit scale "
            f"{window.metres_per_unit:g}); the model was trained on people 1.5-1.95 m tall: check the "
            f"armature's scale or Scene › Units › Unit Scale")
    return window
