"""Contact modes on a keyed rig (solve/contact_modes.py through the API, real bpy): Never leaves the
forecast feet as they are, Always pins a sliding foot to the floor, Ground never pins a foot to a table top."""
from __future__ import annotations

import numpy as np

import blender_scenes as bs
import forecast_rigs

J = forecast_rigs.JOINTS.index
LEGS = {"left_foot": ("left_knee", "left_ankle", "left_foot"),
        "right_foot": ("right_knee", "right_ankle", "right_foot")}


def _floor_points(centre, z=0.0, half=1.5, step=0.04):
    xs = np.arange(-half, half + 1e-9, step)
    gx, gy = np.meshgrid(xs + centre[0], xs + centre[1])
    return np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)], 1)


def _key(blender, walk, joints, contacts, points, **settings):
    bpy, a = blender.bpy, blender.api
    maps = np.zeros((len(joints), 22, len(points)), np.float32)
    result = a.key_prediction(bpy.context, walk, joints, contacts, contact_maps=maps, scene_points=points,
                              settings=a.ForecastSettings(blend_frames=0, contact_preview=False, motion_paths=False,
                                                          **settings))
    return result, np.array([bs.evaluated_heads(bpy, walk, f) for f in result.frames])


def _sliding_foot(bpy, walk, lift=0.0):
    """The lower foot at frame 60, its leg sliding forward 3 mm a frame (raised by `lift`)."""
    last = bs.evaluated_heads(bpy, walk, 60)
    name = min(LEGS, key=lambda n: last[J(n)][2])
    forward = last[J(name)] - last[0]
    forward[2] = 0
    forward /= np.linalg.norm(forward)
    joints = np.repeat(last[None], 30, axis=0)
    t = np.arange(1, 31)[:, None]
    for joint in LEGS[name]:
        joints[:, J(joint)] += t * 0.003 * forward + [0, 0, lift]
    return J(name), joints


def test_never_leaves_the_feet_and_always_pins_a_sliding_foot_to_the_floor(blender, walk):
    bpy = blender.bpy
    foot, joints = _sliding_foot(bpy, walk)
    assert joints[0, foot, 2] < 0.12                          # the walk's lower foot is near its floor (z = 0)
    points = _floor_points(joints[0, 0])
    contacts = np.zeros((30, 22, 4))                         # the network saw no contact

    _, never = _key(blender, walk, joints, contacts, points, feet_contact="NEVER")
    _, auto = _key(blender, walk, joints, contacts, points, feet_contact="AUTO")
    _, always = _key(blender, walk, joints, contacts, points, feet_contact="ALWAYS", cleanup_distance=0.15)

    assert np.linalg.norm(never[-1, foot] - never[0, foot]) > 0.07     # slides with the forecast
    assert np.abs(auto - never).max() < 1e-5                           # no flags: nothing to pin
    steps = np.linalg.norm(np.diff(always[:, foot], axis=0), axis=1)
    assert steps.max() <= 0.002                                        # planted where it was
    assert always[:, foot, 2].min() >= joints[0, foot, 2] - 1e-3       # and not sunk


def test_ground_never_pins_a_foot_to_a_table_top(blender, walk):
    bpy = blender.bpy
    foot, joints = _sliding_foot(bpy, walk, lift=0.72)        # the network put the foot on a table
    top = joints[0, foot, 2] - 0.01
    points = np.concatenate([_floor_points(joints[0, 0]), _floor_points(joints[0, foot], z=top, half=0.4)])
    contacts = np.zeros((30, 22, 4))
    contacts[:, foot] = np.concatenate([joints[:, foot, :2], np.full((30, 1), top), np.ones((30, 1))], axis=1)

    _, never = _key(blender, walk, joints, contacts, points, feet_contact="NEVER")
    _, ground = _key(blender, walk, joints, contacts, points, feet_contact="GROUND")
    _, auto = _key(blender, walk, joints, contacts, points, feet_contact="AUTO")

    assert np.abs(ground - never).max() < 1e-5
    assert np.abs(auto[:, foot] - never[:, foot]).max() > 0.01        # Auto takes the network's word for it
