"""Reading the past from the installed add-on: evaluated world-space joints, rates, units, reports."""
from __future__ import annotations

import re

import numpy as np
import pytest

import blender_scenes as bs
import forecast_rigs


def at_30_fps(bpy):
    bpy.context.scene.render.fps, bpy.context.scene.render.fps_base = 30, 1.0


def read(blender, obj, frame, past=30, fps=30.0):
    api = blender.submodule("contact_forecast_addon.api")
    rig_read = blender.submodule("contact_forecast_addon.read.past")
    jmap = api.resolve_joint_map(obj)
    return rig_read.read_past(blender.bpy.context, obj, jmap, frame, past, fps, future_count=4)


def expected_joints(bpy, obj, frames, names=None):
    scale = bpy.context.scene.unit_settings.scale_length
    return np.stack([bs.evaluated_heads(bpy, obj, f, names) for f in frames]) * scale


def test_joints_of_a_scaled_rotated_parented_armature_are_world_space(blender, blender_scene):
    bpy = blender.bpy
    from mathutils import Euler

    at_30_fps(bpy)
    parent = bpy.data.objects.new("Vehicle", None)
    bpy.context.scene.collection.objects.link(parent)
    parent.location = (3.0, -2.0, 0.5)
    parent.rotation_euler = Euler((0.1, 0.0, 0.7))
    parent.scale = (2.0, 2.0, 2.0)
    rig = bs.build_rig(bpy)
    rig.parent = parent
    rig.location = (0.2, 0.1, 0.0)
    rig.rotation_euler = Euler((0.0, 0.0, -0.4))
    rig.scale = (0.5, 0.5, 0.5)
    bs.key_walk(bpy, rig)
    # a constraint on the object is part of its world transform too
    con = rig.constraints.new('LIMIT_LOCATION')
    con.use_max_x, con.max_x = True, 3.3
    bpy.context.scene.frame_set(50)

    window = read(blender, rig, 50)

    want = expected_joints(bpy, rig, np.arange(21, 51))
    assert np.abs(window.joints - want).max() < 1e-5
    assert bpy.context.scene.frame_current == 50          # the frame is restored
    assert window.padded == 0
    # the world pelvis is where the object's world matrix puts the pose bone
    mw = np.array(rig.matrix_world)
    head = np.array(rig.pose.bones["pelvis"].head)
    assert np.allclose(window.joints[-1, 0], mw[:3, :3] @ head + mw[:3, 3], atol=1e-5)


@pytest.mark.parametrize("fps, fps_base", [(24, 1.0), (30000, 1001.0), (60, 1.0)])
def test_other_scene_rates_are_read_at_30_fps(blender, blender_scene, fps, fps_base):
    bpy = blender.bpy
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = fps, fps_base
    rig = bs.build_rig(bpy)
    bs.key_walk(bpy, rig, frames=range(1, 160))
    frame = 90

    window = read(blender, rig, frame)

    rate = fps / fps_base
    frames = frame - (29 - np.arange(30)) * rate / 30.0
    assert np.allclose(window.frames, frames)
    assert np.abs(window.joints - expected_joints(bpy, rig, frames)).max() < 1e-5
    # the walk moves at 1.2 m/s whatever the scene's rate: 4 cm per 30 fps frame
    steps = np.linalg.norm(np.diff(window.joints[:, 0, :2], axis=0), axis=-1)
    assert np.allclose(steps, 1.2 / 30, atol=2e-3)


def test_an_euler_mode_rig_reads_the_same_joints_as_a_quaternion_rig(blender, blender_scene):
    bpy = blender.bpy
    at_30_fps(bpy)
    quat = bs.build_rig(bpy, "Quat")
    bs.key_walk(bpy, quat)
    euler = bs.build_rig(bpy, "Euler", rotation_mode='ZXY')
    bs.key_walk(bpy, euler)

    a, b = read(blender, quat, 45), read(blender, euler, 45)

    assert np.abs(a.joints - b.joints).max() < 1e-4
    assert np.abs(b.joints - expected_joints(bpy, euler, np.arange(16, 46))).max() < 1e-5


def test_unit_scale_turns_scene_units_into_metres(blender, blender_scene):
    bpy = blender.bpy
    at_30_fps(bpy)
    rig = bs.build_rig(bpy)
    rig.scale = (100.0, 100.0, 100.0)               # a centimetre scene: 1 unit = 1 cm
    bpy.context.scene.unit_settings.scale_length = 0.01
    bs.key_walk(bpy, rig)

    window = read(blender, rig, 40)

    rest = forecast_rigs.rest_joints()
    assert abs(np.linalg.norm(window.joints[-1, 1] - window.joints[-1, 2]) - np.linalg.norm(rest[1] - rest[2])) < 1e-5
    assert np.abs(window.joints - expected_joints(bpy, rig, np.arange(11, 41))).max() < 1e-5


def test_a_window_before_the_first_frame_is_padded_with_the_first_pose(blender, blender_scene):
    bpy = blender.bpy
    at_30_fps(bpy)
    rig = bs.build_rig(bpy)
    bs.key_walk(bpy, rig)
    bpy.context.scene.frame_start = 5

    window = read(blender, rig, 20)

    assert window.padded == 14
    assert np.allclose(window.joints[:15], window.joints[0])
    assert np.abs(window.joints[14:] - expected_joints(bpy, rig, np.arange(5, 21))).max() < 1e-5


def test_reports_for_padding_stepped_blocking_and_body_size(blender, blender_scene, tmp_path):
    bpy = blender.bpy
    at_30_fps(bpy)
    api = blender.submodule("contact_forecast_addon.api")
    c, m = bs.write_checkpoints(tmp_path)
    settings = api.ForecastSettings(contact_weights=str(c), motion_weights=str(m))
    rig = bs.build_rig(bpy)
    bs.key_walk(bpy, rig, frames=range(1, 121, 4), interpolation='CONSTANT')
    bpy.context.scene.frame_start = 20
    rig.scale = (10.0, 10.0, 10.0)
    bs.add_floor(bpy, size=200)

    result = api.forecast(bpy.context, rig, frame=40, settings=settings)

    text = "\n".join(result.warnings)
    assert "padded with the pose at that frame" in text
    assert "looks stepped" in text
    assert re.search(r"measures about 17\.\d\d m tall .* trained on people 1\.5-1\.95 m tall", text)
