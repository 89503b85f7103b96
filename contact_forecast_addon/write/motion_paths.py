"""Blender's own motion paths of the root, the feet and the hands over a forecast (bpy).

Motion paths are computed by Blender's operator (`pose.paths_calculate`), which wants the rig in Pose
mode with the bones selected: the rig's mode, the active object and the bones' selection are set for
it and put back. Before the first forecast shows paths, the user's own state is saved on the rig
(PATHS: which bones had paths, the path settings, the selection), so that Clear and Apply restore it,
after save and reopen too; a later forecast replaces only the forecast's paths. The mode is the user's
throughout.
"""
from __future__ import annotations

import bpy

from ..blender_data.held_previews import held_previews

PATHS = "contact_forecast_paths"       # on the armature object: the user's motion-path state
JOINTS = ("pelvis", "left_foot", "right_foot", "left_wrist", "right_wrist")
# Bone selection: on the bone (4.2-4.5), on the pose bone (5.0+).
SELECT_ON_POSE_BONE = "select" in bpy.types.PoseBone.bl_rna.properties
_VIZ = ("type", "range", "bake_location", "frame_start", "frame_end", "frame_before", "frame_after", "frame_step")


def path_bones(obj, joint_map: dict) -> list[str]:
    """The rig's bones for the root, the feet and the hands (joint_map: model joint -> bone name)."""
    return [joint_map[j] for j in JOINTS if j in joint_map and joint_map[j] in obj.pose.bones]


def _selectable(obj) -> list:
    """The rig's bones as Blender stores their selection."""
    return list(obj.pose.bones) if SELECT_ON_POSE_BONE else list(obj.data.bones)


def _state(obj) -> dict:
    viz = obj.pose.animation_visualization.motion_path
    return {"selected": [b.name for b in _selectable(obj) if b.select],
            "paths": [pb.name for pb in obj.pose.bones if pb.motion_path is not None],
            "viz": {k: getattr(viz, k) for k in _VIZ}}


def _in_pose_mode(context, obj, selected: list[str], run) -> None:
    """run() with `obj` active in Pose mode and only `selected` bones selected; then the mode, active
    object and selection as they were."""
    view_layer = context.view_layer
    active, mode = view_layer.objects.active, obj.mode
    selection = {b.name: b.select for b in _selectable(obj)}
    with context.temp_override(active_object=obj, object=obj, selected_objects=[obj]):
        try:
            view_layer.objects.active = obj
            if obj.mode != 'POSE':
                bpy.ops.object.mode_set(mode='POSE')
            for b in _selectable(obj):
                b.select = b.name in selected
            run()
        finally:
            for b in _selectable(obj):
                b.select = selection.get(b.name, False)
            if obj.mode != mode:
                bpy.ops.object.mode_set(mode=mode)
            view_layer.objects.active = active


def _calculate(context, obj, bones: list[str], viz_values: dict) -> None:
    def run():
        viz = obj.pose.animation_visualization.motion_path
        for k, v in viz_values.items():
            setattr(viz, k, v)
        bpy.ops.pose.paths_clear(only_selected=False)
        if bones:
            bpy.ops.pose.paths_calculate(display_type=viz.type, range=viz.range, bake_location=viz.bake_location)
    with held_previews():                   # each path frame would rebuild the previews too
        _in_pose_mode(context, obj, bones, run)


def show_motion_paths(context, obj, bones: list[str], start: int, end: int) -> str:
    """Paths of `bones` over frames start..end, the user's own state saved first (once). Returns a
    warning ("" when none): a rig that cannot enter Pose mode here shows no paths, and the forecast stands."""
    if context.view_layer.objects.get(obj.name) is None:
        return f"No motion paths: {obj.name!r} is not in the view layer"
    if obj.get(PATHS) is None:
        obj[PATHS] = _state(obj)
    try:
        _calculate(context, obj, bones, {"type": 'RANGE', "range": 'MANUAL', "bake_location": 'HEADS',
                                         "frame_start": int(start), "frame_end": int(end), "frame_step": 1})
    except RuntimeError as e:
        return f"No motion paths on {obj.name!r}: {str(e).strip()}"
    return ""


def restore_motion_paths(context, obj) -> None:
    """The user's own motion paths, path settings, selection and mode, as before the first forecast
    that showed paths (nothing when none did)."""
    saved = obj.get(PATHS)
    if saved is None:
        return
    state = saved.to_dict() if hasattr(saved, "to_dict") else dict(saved)    # a copy: the property goes now
    del obj[PATHS]
    if context.view_layer.objects.get(obj.name) is None:
        return
    viz = dict(state.get("viz", {}))
    paths = [n for n in state.get("paths", []) if n in obj.pose.bones]
    try:
        _calculate(context, obj, paths, viz)
    except RuntimeError:
        return
    selected = set(state.get("selected", []))
    for b in _selectable(obj):
        b.select = b.name in selected
