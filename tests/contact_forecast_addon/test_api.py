"""The forecast pipeline on the installed add-on (api.py): the keyed rig follows the prediction at any
frame rate and rotation mode, contacts are pinned, the forecast eases out of the past, and the API is
reachable as `contact_forecast`."""
from __future__ import annotations

import sys

import numpy as np
import pytest

import blender_scenes as bs
import forecast_rigs

J = forecast_rigs.JOINTS.index

def angle(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b)))

def assert_follows_prediction(bpy, rig, result):
    """Every mapped bone points within 3° of the predicted joint direction; the root within 1 cm."""
    worst, root = 0.0, 0.0
    for k, frame in enumerate(result.frames):
        heads = bs.evaluated_heads(bpy, rig, frame)
        want = result.joints[k]
        for parent, child in forecast_rigs.PRIMARY.items():
            p, c = J(parent), J(child)
            worst = max(worst, angle(heads[c] - heads[p], want[c] - want[p]))
        root = max(root, np.linalg.norm(heads[0] - want[0]))
    assert worst < 3.0
    assert root < 0.01

def test_every_forecast_frame_follows_the_predicted_joints(blender, walk):
    bpy = blender.bpy
    result = blender.api.forecast(bpy.context, walk, settings=blender.api.ForecastSettings(contact_cleanup=False))

    assert list(result.frames) == list(range(61, 121))
    assert result.joints.shape == (60, 22, 3) and result.network_joints.shape == (60, 22, 3)
    assert result.scene_points.shape == (256, 3) and result.contact_maps.shape == (60, 22, 256)
    steps = {"read_past", "sample_scene", "contact_net", "motion_net", "retarget", "keying", "total"}
    assert steps <= set(result.timings)
    assert_follows_prediction(bpy, walk, result)
    # after the blend, the keyed joints are the network's
    assert np.allclose(result.joints[8:], result.network_joints[8:], atol=1e-5)

def test_a_transformed_euler_rig_in_a_24_fps_scene_follows_the_prediction(blender, blender_scene, weights):
    bpy = blender.bpy
    from mathutils import Euler

    scene = bpy.context.scene
    scene.render.fps = 24
    parent = bpy.data.objects.new("Boat", None)
    scene.collection.objects.link(parent)
    parent.location, parent.rotation_euler, parent.scale = (2, 1, 0.3), Euler((0, 0, 0.8)), (2, 2, 2)
    rig = bs.build_rig(bpy, rotation_mode='XYZ')
    rig.parent = parent
    rig.rotation_euler, rig.scale = Euler((0, 0, -0.3)), (0.5, 0.5, 0.5)
    bs.key_walk(bpy, rig)
    floor = bs.add_floor(bpy)
    floor.location.z = 0.3
    scene.frame_set(48)

    result = blender.api.forecast(bpy.context, rig, settings=blender.api.ForecastSettings(contact_cleanup=False))

    assert list(result.frames) == list(range(49, 97))            # two seconds at 24 fps
    assert_follows_prediction(bpy, rig, result)
    paths = {fc.data_path.rsplit(".", 1)[1] for fc in bs.all_fcurves(bpy, rig.animation_data.action)}
    assert "rotation_euler" in paths and "rotation_quaternion" not in paths

def test_euler_axis_angle_and_quaternion_keys_are_continuous(blender, walk):
    """Each key is the representation of its rotation nearest the key before: no Euler flips or 2π
    jumps (mathutils' compatible Euler is the reference), no axis or quaternion sign flips."""
    bpy = blender.bpy
    from mathutils import Euler

    modes = {}
    for pb in walk.pose.bones:
        modes[pb.name] = ('ZYX' if pb.name.startswith("left") else
                          'AXIS_ANGLE' if pb.name.startswith("right") else 'QUATERNION')
        pb.rotation_mode = modes[pb.name]
    result = blender.api.forecast(bpy.context, walk, settings=blender.api.ForecastSettings(contact_cleanup=False))
    assert_follows_prediction(bpy, walk, result)
    curves = {}
    for fc in bs.all_fcurves(bpy, walk.animation_data.action):
        if "rotation" in fc.data_path:
            co = np.empty(2 * len(fc.keyframe_points))
            fc.keyframe_points.foreach_get("co", co)
            curves.setdefault(fc.data_path, {})[fc.array_index] = co[1::2][co[0::2] >= 60]
    checked = set()
    for path, channels in curves.items():
        bone = path.split('"')[1]
        mode = modes[bone]
        prop = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(mode, "rotation_euler")
        if not path.endswith(prop):
            continue                     # the user's keys of the mode the bone had before
        values = np.stack([channels[i] for i in sorted(channels)], -1)
        for prev, cur in zip(values[:-1], values[1:]):
            if mode == 'QUATERNION':
                assert prev @ cur > 0, path
            elif mode == 'AXIS_ANGLE':
                assert prev[1:] @ cur[1:] > 0 or min(abs(prev[0]), abs(cur[0])) < 1e-3, path
            else:
                nearest = Euler(cur, mode).to_matrix().to_euler(mode, Euler(prev, mode))
                assert np.allclose(nearest, cur, atol=1e-4), path
        checked.add(mode)
    assert checked == {'ZYX', 'AXIS_ANGLE', 'QUATERNION'}

def test_the_contact_cleanup_pins_a_planted_foot(blender, walk):
    bpy = blender.bpy
    a = blender.api
    last = bs.evaluated_heads(bpy, walk, 60)
    toe = last[J("left_foot")].copy()
    toward = toe - last[0]
    toward[2] = 0
    toward /= np.linalg.norm(toward)
    t = np.arange(1, 31)[:, None, None]
    joints = last[None] + np.minimum(t, 20) * 0.006 * toward + np.minimum(t, 10) * [0, 0, -0.003]
    contacts = np.zeros((30, 22, 4))
    contacts[:, J("left_foot")] = [*toe, 1.0]

    result = a.key_prediction(bpy.context, walk, joints, contacts,   # pinned while within 0.3 m of its contact
                              settings=a.ForecastSettings(contact_cleanup=True, blend_frames=0, cleanup_distance=0.3))

    feet = np.array([bs.evaluated_heads(bpy, walk, f)[J("left_foot")] for f in result.frames])
    assert np.linalg.norm(feet - toe, axis=1).max() < 0.02
    assert np.linalg.norm(np.diff(feet, axis=0), axis=1).max() <= 0.002
    # within the default 5 cm only: let go once the forecast foot has moved on
    a.key_prediction(bpy.context, walk, joints, contacts, settings=a.ForecastSettings(blend_frames=0))
    near = np.array([bs.evaluated_heads(bpy, walk, f)[J("left_foot")] for f in result.frames])
    assert np.linalg.norm(near[-1] - toe) > 0.1
    # without the cleanup the same foot travels with the body
    a.key_prediction(bpy.context, walk, joints, contacts,
                     settings=a.ForecastSettings(contact_cleanup=False, blend_frames=0))
    free = np.array([bs.evaluated_heads(bpy, walk, f)[J("left_foot")] for f in result.frames])
    assert np.linalg.norm(free[-1] - toe) > 0.1

@pytest.mark.parametrize("cleanup", [False, True])
def test_the_first_forecast_frame_does_not_pop(blender, walk, cleanup):
    bpy = blender.bpy
    past = np.array([bs.evaluated_heads(bpy, walk, f) for f in range(31, 61)])
    largest_step = np.linalg.norm(np.diff(past, axis=0), axis=-1).max()

    blender.api.forecast(bpy.context, walk, settings=blender.api.ForecastSettings(contact_cleanup=cleanup))

    jump = np.linalg.norm(bs.evaluated_heads(bpy, walk, 61) - bs.evaluated_heads(bpy, walk, 60), axis=-1).max()
    assert jump <= largest_step + 1e-4
    # and the past itself is what the user keyed
    again = np.array([bs.evaluated_heads(bpy, walk, f) for f in range(31, 61)])
    assert np.abs(again - past).max() < 1e-5

def test_an_empty_neighbourhood_forecasts_without_contacts_and_says_so(blender, blender_scene, weights):
    bpy = blender.bpy
    bpy.context.scene.render.fps = 30
    rig = bs.build_rig(bpy)
    bs.key_walk(bpy, rig)
    far = bs.add_floor(bpy, size=2.0)
    far.location = (40.0, 0.0, 0.0)
    bpy.context.scene.frame_set(60)

    result = blender.api.forecast(bpy.context, rig)

    assert result.scene_points.shape == (0, 3) and result.contacts_found == 0
    assert any("no scene points within 2.5 m" in w and "without contacts" in w for w in result.warnings)
    assert len(result.frames) == 60

def test_the_api_is_importable_without_the_repository_module_name(blender, walk):
    import importlib

    api_module = importlib.import_module("contact_forecast")
    assert api_module is blender.api
    result = api_module.forecast(blender.bpy.context, "Hero", settings=api_module.ForecastSettings(frames=10))
    assert len(result.frames) == 10 and "contact_forecast" in sys.modules

def test_a_rig_animated_by_nla_strips_keeps_its_past(blender, blender_scene, weights):
    bpy = blender.bpy
    bpy.context.scene.render.fps = 30
    rig = bs.build_rig(bpy)
    bs.key_walk(bpy, rig)
    walk_action = rig.animation_data.action
    track = rig.animation_data.nla_tracks.new()
    track.strips.new("walk", 1, walk_action)
    rig.animation_data.action = None
    bpy.context.scene.frame_set(60)
    bs.add_floor(bpy)
    frames = (12.0, 40.5, 59.0, 60.0)
    past = np.array([bs.evaluated_heads(bpy, rig, f) for f in frames])

    blender.api.forecast(bpy.context, rig)

    assert rig.animation_data.action.name == "Hero [forecast]"
    assert np.abs(np.array([bs.evaluated_heads(bpy, rig, f) for f in frames]) - past).max() < 1e-5
    blender.api.clear(bpy.context, rig)
    assert rig.animation_data.action is None and rig.animation_data.action_extrapolation == 'HOLD'
    assert [x.name for x in bpy.data.actions] == [walk_action.name]

def test_an_armature_moving_at_object_level_is_solved_in_its_moving_frame(blender, walk):
    bpy = blender.bpy
    # the object itself travels sideways (object keys in the same action as the bones)
    for f, x in ((1, 0.0), (200, 4.0)):
        walk.location.x = x
        walk.keyframe_insert("location", index=0, frame=f)
    for fc in bs.all_fcurves(bpy, walk.animation_data.action):
        if fc.data_path == "location":
            for kp in fc.keyframe_points:
                kp.interpolation = 'LINEAR'
    bpy.context.scene.frame_set(60)

    result = blender.api.forecast(bpy.context, walk, settings=blender.api.ForecastSettings(contact_cleanup=False))

    assert_follows_prediction(bpy, walk, result)
