"""Motion paths of the root, feet and hands after a forecast; the user's own paths, selection and mode
back after Clear and Apply (write/motion_paths.py)."""
from __future__ import annotations

import numpy as np

PATH_BONES = {"pelvis", "left_foot", "right_foot", "left_wrist", "right_wrist"}


def _selectable(rig) -> list:
    """Bone selection lives on the bones in 4.2-4.5 and on the pose bones in 5.0."""
    return list(rig.pose.bones) if hasattr(rig.pose.bones[0], "select") else list(rig.data.bones)


def _selected(rig) -> set:
    return {b.name for b in _selectable(rig) if b.select}


def _paths(rig) -> dict:
    """bone -> (first frame, last frame) of each motion path on the rig (Blender's frame_end is one past it)."""
    return {pb.name: (pb.motion_path.frame_start, pb.motion_path.frame_start + len(pb.motion_path.points) - 1)
            for pb in rig.pose.bones if pb.motion_path is not None}


def _users_own_path(bpy, rig, bone: str) -> None:
    """A path the animator made: the scene range on `bone`, in Pose mode, then back to Object mode."""
    viz = rig.pose.animation_visualization.motion_path
    viz.type, viz.range = 'RANGE', 'SCENE'
    bpy.context.view_layer.objects.active = rig
    with bpy.context.temp_override(active_object=rig, object=rig):
        bpy.ops.object.mode_set(mode='POSE')
        for b in _selectable(rig):
            b.select = b.name == bone
        bpy.ops.pose.paths_calculate(display_type='RANGE', range='SCENE', bake_location='HEADS')
        bpy.ops.object.mode_set(mode='OBJECT')
    for b in _selectable(rig):
        b.select = b.name in ("spine1", "head")


def test_a_forecast_shows_the_paths_of_the_root_feet_and_hands_over_its_frames(blender, walk):
    bpy = blender.bpy
    result = blender.api.forecast(bpy.context, walk, settings=blender.api.ForecastSettings(frames=30))
    paths = _paths(walk)
    assert set(paths) == PATH_BONES
    assert all(p == (result.frame, int(result.frames[-1])) for p in paths.values()), paths
    # the path follows the keyed forecast: the pelvis path's last point is the pelvis head there
    pb = walk.pose.bones["pelvis"]
    bpy.context.scene.frame_set(int(result.frames[-1]))
    head = np.array(walk.matrix_world @ pb.head)
    assert np.abs(np.array(pb.motion_path.points[-1].co) - head).max() < 1e-4
    assert "motion_paths" in result.timings


def test_clear_brings_back_the_users_own_paths_selection_and_mode(blender, walk):
    bpy = blender.bpy
    _users_own_path(bpy, walk, "spine2")
    scene = bpy.context.scene
    viz = walk.pose.animation_visualization.motion_path
    own = _paths(walk)
    assert own == {"spine2": (scene.frame_start, scene.frame_end)}

    blender.api.forecast(bpy.context, walk, settings=blender.api.ForecastSettings(frames=30))
    assert set(_paths(walk)) == PATH_BONES and walk.mode == 'OBJECT'
    assert _selected(walk) == {"spine1", "head"}
    blender.api.forecast(bpy.context, walk, settings=blender.api.ForecastSettings(frames=20))   # again
    blender.api.clear(bpy.context, walk)

    assert _paths(walk) == own and viz.range == 'SCENE'
    assert walk.mode == 'OBJECT' and _selected(walk) == {"spine1", "head"}
    assert "contact_forecast_paths" not in walk


def test_apply_brings_back_the_users_paths_and_no_paths_are_made_when_turned_off(blender, walk):
    bpy = blender.bpy
    blender.api.forecast(bpy.context, walk, settings=blender.api.ForecastSettings(frames=30))
    blender.api.apply(bpy.context, walk)
    assert _paths(walk) == {}
    blender.api.forecast(bpy.context, walk, settings=blender.api.ForecastSettings(frames=30, motion_paths=False))
    assert _paths(walk) == {}
