"""The contact-point empties (write/empties.py): the tracks made from contact points (numpy), and the
empties a forecast keys on its contact points, hidden while their joint is not in contact."""
from __future__ import annotations

import numpy as np

import blender_scenes as bs
import forecast_rigs
from addon_source import addon_module
from contact_visuals import forecast

ce = addon_module("write.empties")

J = forecast_rigs.JOINTS.index


def contacts(flags: np.ndarray) -> np.ndarray:
    """Contact points [K, J, 4] whose point at frame k, joint j is (k, j, 0) where flagged."""
    k, j = np.indices(flags.shape)
    out = np.stack([k, j, np.zeros_like(k), flags], -1).astype(float)
    out[..., :3] *= flags[..., None]
    return out

def test_tracks_are_made_only_for_joints_that_touch():
    flags = np.zeros((6, 4))
    flags[2:4, 1] = 1
    flags[5, 3] = 1
    tracks = ce.contact_tracks(contacts(flags))
    assert list(tracks.joints) == [1, 3]
    assert tracks.in_contact.tolist() == [[False, False], [False, False], [True, False], [True, False],
                                          [False, False], [False, True]]

def test_out_of_contact_an_empty_holds_its_last_contact_and_before_its_first_the_first():
    flags = np.zeros((7, 1))
    flags[2, 0] = flags[4, 0] = 1
    tracks = ce.contact_tracks(contacts(flags))
    held = tracks.locations[:, 0, 0]          # x = the frame the point was taken from
    assert held.tolist() == [2, 2, 2, 2, 4, 4, 4]

def test_no_contacts_make_no_tracks():
    tracks = ce.contact_tracks(np.zeros((5, 22, 4)))
    assert tracks.joints.shape == (0,) and tracks.locations.shape == (5, 0, 3)

def assert_empties_show_the_contacts(bpy, result, contacts):
    """One empty per joint in contact on some frame; on every keyed frame it sits on its contact point,
    a sampled scene point, while the joint is in contact, and is shrunk to nothing while it is not."""
    touching = np.flatnonzero((contacts[..., 3] > 0.5).any(axis=0))
    assert len(touching) > 0, "the forecast should find contacts for this test to mean anything"
    names = {f"Hero contact {forecast_rigs.JOINTS[j]}": j for j in touching}
    assert sorted(result.contact_empties) == sorted(names)
    collection = bpy.data.collections["Hero [forecast]"]
    assert {ob.name for ob in collection.objects if ob.type == 'EMPTY'} == set(names)
    shown = hidden = 0
    for k, frame in enumerate(result.frames):
        bpy.context.scene.frame_set(int(frame))
        for name, j in names.items():
            empty = bpy.data.objects[name]
            location, scale = np.array(empty.matrix_world.translation), np.array(empty.scale)
            if contacts[k, j, 3] > 0.5:
                assert np.allclose(scale, 1.0) and empty["contact"] == 1.0
                assert np.abs(location - contacts[k, j, :3]).max() < 1e-4
                assert np.linalg.norm(result.scene_points - location, axis=1).min() < 1e-4
                shown += 1
            else:
                assert np.all(scale == 0.0) and empty["contact"] == 0.0
                hidden += 1
    assert shown == int((contacts[:, touching, 3] > 0.5).sum())
    return shown, hidden

def test_the_forecasts_empties_sit_on_its_sampled_scene_points(blender, walk):
    bpy = blender.bpy
    result = forecast(blender, walk)
    assert len(result.frames) == len(result.contact_points)          # scene and model both at 30 fps
    shown, _ = assert_empties_show_the_contacts(bpy, result, result.contact_points)
    assert shown > 0

def contact_pattern(points: np.ndarray) -> np.ndarray:
    """Contact points [30, 22, 4] on given scene points: the left foot touches on frames 0-9 and 20-29
    (moving from point to point), the right wrist on frames 5-14, no other joint ever."""
    cp = np.zeros((30, 22, 4))
    for k in list(range(10)) + list(range(20, 30)):
        cp[k, J("left_foot")] = [*points[k], 1.0]
    for k in range(5, 15):
        cp[k, J("right_wrist")] = [*points[40 + k], 1.0]
    return cp

def keyed_contacts(blender, rig, points, contacts, **settings):
    bpy = blender.bpy
    a = blender.api
    joints = bs.evaluated_heads(bpy, rig, 60)[None].repeat(len(contacts), 0)
    maps = np.zeros((len(contacts), 22, len(points)), np.float32)
    return a.key_prediction(bpy.context, rig, joints, contacts, contact_maps=maps, scene_points=points,
                            settings=a.ForecastSettings(contact_cleanup=False, **settings))

def test_an_empty_is_hidden_exactly_on_the_frames_its_joint_is_not_in_contact(blender, walk):
    bpy = blender.bpy
    points = np.random.default_rng(1).uniform(-1, 1, (64, 3))
    contacts = contact_pattern(points)
    result = keyed_contacts(blender, walk, points, contacts)
    shown, hidden = assert_empties_show_the_contacts(bpy, result, contacts)
    assert (shown, hidden) == (30, 30)

def test_empties_are_hidden_outside_the_forecast_and_keyed_with_constant_interpolation(blender, walk):
    bpy = blender.bpy
    points = np.random.default_rng(1).uniform(-1, 1, (64, 3))
    contacts = contact_pattern(points)
    result = keyed_contacts(blender, walk, points, contacts)
    empties = [bpy.data.objects[n] for n in result.contact_empties]
    for empty in empties:
        curves = bs.all_fcurves(bpy, empty.animation_data.action)
        assert {fc.data_path for fc in curves} == {"location", "scale", '["contact"]'}
        for fc in curves:
            assert {kp.interpolation for kp in fc.keyframe_points} == {'CONSTANT'}
    assert [61, 90] == [int(result.frames[0]), int(result.frames[-1])]
    for frame in (60, 91):
        bpy.context.scene.frame_set(frame)
        assert all(tuple(e.scale) == (0, 0, 0) for e in empties)
    foot = bpy.data.objects["Hero contact left_foot"]
    # between two keys an empty stays where it was, and while out of contact it holds its last point
    bpy.context.scene.frame_set(64, subframe=0.5)
    assert np.abs(np.array(foot.location) - points[3]).max() < 1e-6 and foot.scale[0] == 1.0
    bpy.context.scene.frame_set(75)
    assert np.abs(np.array(foot.location) - points[9]).max() < 1e-6 and foot.scale[0] == 0.0


# -- the contact-map preview -----------------------------------------------------------------------------------
