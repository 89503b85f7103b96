"""The version-aware keying helper of the installed add-on: bulk keys, cuts that keep the past."""
from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def keying(blender):
    return blender.submodule("contact_forecast_addon.blender_data.keying")


def keyed_empty(bpy, frames, values, interpolation='BEZIER', smoothing=None):
    obj = bpy.data.objects.new("Prop", None)
    bpy.context.scene.collection.objects.link(obj)
    for f, v in zip(frames, values):
        obj.location.x = v
        obj.keyframe_insert("location", index=0, frame=f)
    action = obj.animation_data.action
    fc = [fc for fc in _curves(action) if fc.data_path == "location"][0]
    for kp in fc.keyframe_points:
        kp.interpolation = interpolation
    if smoothing:
        fc.auto_smoothing = smoothing
    fc.update()
    return obj, fc


def _curves(action):
    if hasattr(action, "layers"):
        return [fc for layer in action.layers for strip in layer.strips for bag in strip.channelbags
                for fc in bag.fcurves]
    return list(action.fcurves)


@pytest.mark.parametrize("interpolation", ["BEZIER", "LINEAR", "CONSTANT"])
@pytest.mark.parametrize("smoothing", ["NONE", "CONT_ACCEL"])
@pytest.mark.parametrize("frame", [40.0, 41.0])                   # inside a segment / on a key
def test_cutting_after_a_frame_keeps_the_curve_up_to_it(blender, blender_scene, keying, interpolation, smoothing,
                                                         frame):
    bpy = blender.bpy
    frames = np.arange(1, 100, 4.0)
    _, fc = keyed_empty(bpy, frames, np.sin(frames * 0.15) * 2, interpolation, smoothing)
    xs = np.linspace(1, frame, 400)
    before = np.array([fc.evaluate(x) for x in xs])

    keying.cut_after(fc, frame)
    keying.add_keys(fc, frame + np.arange(1, 30.0), np.linspace(5, 6, 29))

    after = np.array([fc.evaluate(x) for x in xs])
    assert np.abs(after - before).max() < 1e-5
    assert keying.key_frames(fc).max() == frame + 29 and fc.evaluate(frame + 29) == pytest.approx(6.0)


def test_a_cut_up_to_a_frame_keeps_later_keys(blender, blender_scene, keying):
    bpy = blender.bpy
    frames = np.arange(1, 100, 2.0)
    _, fc = keyed_empty(bpy, frames, np.cos(frames * 0.1))
    xs = np.linspace(1, 60, 300)
    before = np.array([fc.evaluate(x) for x in xs])
    keying.cut_after(fc, 60.0, until=80.0)
    assert set(keying.key_frames(fc)) == set(frames[frames <= 59]) | {60.0} | set(frames[frames > 80])
    assert np.abs(np.array([fc.evaluate(x) for x in xs]) - before).max() < 1e-5


def test_a_curve_that_starts_after_the_frame_holds_its_value_up_to_it(blender, blender_scene, keying):
    bpy = blender.bpy
    _, fc = keyed_empty(bpy, [50.0, 60.0], [3.0, 4.0])
    keying.cut_after(fc, 40.0)
    assert list(keying.key_frames(fc)) == [40.0] and fc.evaluate(10.0) == pytest.approx(3.0)


def prop_with_action(bpy, keying, action_name: str):
    """An empty object "Prop" with a new action assigned: (object, action, its channelbag)."""
    obj = bpy.data.objects.new("Prop", None)
    bpy.context.scene.collection.objects.link(obj)
    action = bpy.data.actions.new(action_name)
    keying.assign_action(obj, action)
    return obj, action, keying.channelbag(obj, action)


def test_keys_go_through_the_assigned_slot_and_animate_the_object(blender, blender_scene, keying):
    bpy = blender.bpy
    obj, action, bag = prop_with_action(bpy, keying, "Made")
    fc = keying.ensure_fcurve(bag, "location", 2, "Object Transforms")
    keying.add_keys(fc, np.arange(1, 11.0), np.arange(10.0) * 0.5)
    bpy.context.scene.frame_set(5)
    assert obj.location.z == pytest.approx(2.0)
    assert keying.ensure_fcurve(bag, "location", 2, "Object Transforms") == fc
    assert [f.data_path for f in keying.iter_fcurves(action)] == ["location"]
    if keying.SLOTTED:
        assert keying.assigned_slot_identifier(obj) == "OBProp"


def test_bulk_keying_writes_every_key_of_many_channels(blender, blender_scene, keying):
    _, _, bag = prop_with_action(blender.bpy, keying, "Many")
    frames = np.arange(1, 1001.0)
    for c in range(200):                                 # 50 bones × 4 quaternion channels
        fc = keying.ensure_fcurve(bag, f'["channel_{c}"]', 0, "group")
        keying.add_keys(fc, frames, np.sin(frames * 0.01 * (c + 1)))
    # (its speed against keyframe_insert is what `make bench` measures)
    assert len(bag.fcurves) == 200
    last = keying.find_fcurve(bag, '["channel_199"]', 0)
    assert np.array_equal(keying.key_frames(last), frames)
    assert last.evaluate(500.0) == pytest.approx(np.sin(500.0 * 0.01 * 200), abs=1e-5)
