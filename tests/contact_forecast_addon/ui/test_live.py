"""Live forecast (ui/live.py), the reused scene sample, cancelling a forecast and undo, in real bpy.

Timers never fire without an event loop, so the tests run the timer's step (`live_update`) with
the time it would be called at."""
from __future__ import annotations

import numpy as np
import pytest

import blender_scenes as bs


@pytest.fixture
def live(blender, walk):
    module = blender.submodule("contact_forecast_addon.ui.live")
    yield module
    module.stop_live()


def file_state(bpy) -> dict:
    """What a cancelled forecast must leave as it was: every data-block's name, every action's keys,
    what each object shows, the forecast records and transforms."""
    kinds = ("objects", "actions", "meshes", "collections", "node_groups", "materials")
    state = {kind: sorted(x.name for x in getattr(bpy.data, kind)) for kind in kinds}
    state["keys"] = {a.name: bs.fcurve_snapshot(bpy, a) for a in bpy.data.actions}
    state["shown"] = {o.name: (o.animation_data.action.name if o.animation_data and o.animation_data.action else "")
                      for o in bpy.data.objects}
    state["records"] = {o.name: repr(o["contact_forecast"].to_dict()) for o in bpy.data.objects
                        if "contact_forecast" in o}
    state["matrices"] = {o.name: np.array(o.matrix_world).round(9).tolist() for o in bpy.data.objects}
    state["frame"] = bpy.context.scene.frame_current
    return state


def shown_bag(bpy, rig):
    return {(fc.data_path, fc.array_index): fc for fc in bs.all_fcurves(bpy, rig.animation_data.action)}


def shift_pelvis_keys(bpy, rig, upto: int, by: float) -> None:
    """Move the pelvis's location keys at or before `upto` by `by` (Blender units, bone axes)."""
    for (path, index), fc in shown_bag(bpy, rig).items():
        if path == f'pose.bones["{bs.SMPLX_NAMES["pelvis"]}"].location':
            for kp in fc.keyframe_points:
                if kp.co.x <= upto:
                    kp.co.y += by
                    kp.handle_left.y += by
                    kp.handle_right.y += by
            fc.update()


def pelvis(bpy, rig, frame) -> np.ndarray:
    return bs.evaluated_heads(bpy, rig, frame)[0]


def test_a_key_changed_before_the_frame_is_forecast_again_and_the_forecast_follows(blender, walk, live):
    bpy = blender.bpy
    ctx = bpy.context
    ctx.scene.contact_forecast.armature = walk
    ctx.window_manager.contact_forecast_live = True
    assert live.watching() == walk.name
    assert live.live_update(ctx, now=100.0) == "waiting"          # no forecast yet: after the delay
    assert live.live_update(ctx, now=100.5) == "forecast"
    assert walk["contact_forecast"]["frame"] == 60
    before = pelvis(bpy, walk, 61)
    ctx.scene.frame_set(60)
    assert live.live_update(ctx, now=101.0) == "unchanged"

    shift_pelvis_keys(bpy, walk, 60, 0.4)
    assert live.live_update(ctx, now=102.0) == "waiting"          # debounced
    assert live.live_update(ctx, now=102.1) == "waiting"
    assert live.live_update(ctx, now=102.5) == "forecast"
    moved = pelvis(bpy, walk, 60)
    after = pelvis(bpy, walk, 61)
    assert np.linalg.norm(after - before) > 0.3                   # the forecast moved with the past
    assert np.linalg.norm(after - moved) < 0.1                    # and starts where the past now ends
    user = bpy.data.objects[walk.name]["contact_forecast"]["user_action"]
    assert any(fc.data_path.endswith('"].location') and fc.evaluate(59) != 0.0 for fc in bs.all_fcurves(bpy, user))
    ctx.scene.frame_set(60)
    assert live.live_update(ctx, now=103.0) == "unchanged"        # its own forecast is no change
    steps = blender.api.forecast_steps(ctx, walk)                 # the Forecast button between its steps
    next(steps)
    assert live.live_update(ctx, now=104.0) == "busy"
    steps.close()
    assert live.live_update(ctx, now=105.0) == "unchanged"


def test_nothing_is_forecast_again_while_nothing_changes_or_the_frame_stays_in_the_forecast(blender, walk, live):
    bpy = blender.bpy
    ctx = bpy.context
    bpy.context.view_layer.objects.active = walk
    ctx.window_manager.contact_forecast_live = True
    live.live_update(ctx, now=0.0)
    assert live.live_update(ctx, now=1.0) == "forecast"
    end = walk["contact_forecast"]["end"]
    keys = file_state(bpy)["keys"]
    for frame in (60, 75, end):                                   # scrubbing through the forecast
        ctx.scene.frame_set(frame)
        assert live.live_update(ctx, now=2.0 + frame) == "unchanged"
    assert file_state(bpy)["keys"] == keys
    ctx.scene.frame_set(end + 20)                                 # past the forecast: from there
    assert live.live_update(ctx, now=500.0) == "waiting"
    assert live.live_update(ctx, now=501.0) == "forecast"
    assert walk["contact_forecast"]["frame"] == end + 20

    ctx.window_manager.contact_forecast_live = False              # off: the forecast stays as it is
    assert live.watching() == "" and walk["contact_forecast"]["frame"] == end + 20
    assert live.live_update(ctx, now=600.0) == "off"


def test_live_stops_when_the_forecast_is_cleared(blender, walk, live):
    bpy = blender.bpy
    ctx = bpy.context
    live.start_live(ctx, walk)
    live.live_update(ctx, now=0.0)
    assert live.live_update(ctx, now=1.0) == "forecast"
    blender.api.clear(ctx, walk)
    assert live.live_update(ctx, now=2.0) == "off" and live.watching() == ""
    assert "contact_forecast" not in walk


def test_the_scene_sample_is_reused_until_the_geometry_changes(blender, walk):
    bpy, api = blender.bpy, blender.api
    ctx = bpy.context
    first = api.forecast(ctx, walk)
    assert not first.scene_reused and first.contact_empties and first.preview
    again = api.forecast(ctx, walk)                               # its own empties and preview are no change
    assert again.scene_reused
    np.testing.assert_array_equal(again.scene_points, first.scene_points)
    floor = bpy.data.objects["Floor"]
    floor.data.vertices[0].co.z += 0.05                           # a mesh edit
    floor.data.update()
    edited = api.forecast(ctx, walk)
    assert not edited.scene_reused
    assert api.forecast(ctx, walk).scene_reused
    floor.location.z += 0.1                                       # a transform
    moved = api.forecast(ctx, walk)
    assert not moved.scene_reused
    assert abs(np.median(moved.scene_points[:, 2]) - np.median(edited.scene_points[:, 2]) - 0.1) < 0.02


@pytest.mark.parametrize("shown, extend", [(False, False), (True, False), (False, True)],
                         ids=["first forecast", "replacing one, with a key set on it", "extended"])
def test_a_cancelled_forecast_leaves_the_file_as_it_was(blender, walk, shown, extend):
    bpy, api = blender.bpy, blender.api
    ctx = bpy.context
    settings = api.ForecastSettings(extend=extend, extend_to=4.0)
    if shown:
        api.forecast(ctx, walk, frame=50)
        walk.pose.bones[bs.SMPLX_NAMES["left_knee"]].rotation_quaternion = (0.9, 0.3, 0.0, 0.0)
        walk.keyframe_insert(f'pose.bones["{bs.SMPLX_NAMES["left_knee"]}"].rotation_quaternion', frame=58)
        ctx.scene.frame_set(60)
    before = file_state(bpy)
    steps = []
    while True:
        calls = []

        def stop_at(fraction, text, calls=calls):
            calls.append(text)
            return len(calls) <= len(steps)

        try:
            api.forecast(ctx, walk, settings=settings, progress=stop_at)
        except api.ForecastCancelled as e:
            assert "nothing was changed" in str(e)
            assert file_state(bpy) == before, f"cancelled at {calls[-1]!r}"
            steps.append(calls[-1])
            continue
        break
    middle = (["Forecasting block 1 of 2", "Forecasting block 2 of 2"] if extend
              else ["Sampling the scene, running the networks"])
    assert steps == ["Loading the model", "Reading the past", *middle, "Keying the forecast"]
    assert walk["contact_forecast"]["frame"] == 60                # not cancelled: keyed


def test_undo_after_an_edit_returns_to_the_forecast_before_it(blender, walk, live):
    bpy = blender.bpy
    ctx = bpy.context
    name = walk.name
    live.start_live(ctx, walk)
    live.live_update(ctx, now=0.0)
    assert live.live_update(ctx, now=1.0) == "forecast"
    bpy.ops.ed.undo_push(message="Forecast")
    before = file_state(bpy)
    shift_pelvis_keys(bpy, walk, 60, 0.4)
    bpy.ops.ed.undo_push(message="Move keys")
    live.live_update(ctx, now=2.0)
    assert live.live_update(ctx, now=3.0) == "forecast"          # no undo step of its own
    assert file_state(bpy)["keys"] != before["keys"]
    bpy.ops.ed.undo()
    assert file_state(bpy) == before                              # the keys and the forecast before the edit
    rig = bpy.data.objects[name]                                  # undo made new Python objects
    live.live_update(ctx, now=4.0)
    assert live.live_update(ctx, now=5.0) == "forecast"          # Live follows the undo
    assert rig["contact_forecast"]["frame"] == 60


def test_a_file_saved_with_live_on_opens_with_live_off(blender, walk, live, tmp_path):
    bpy = blender.bpy
    ctx = bpy.context
    ctx.view_layer.objects.active = walk
    ctx.window_manager.contact_forecast_live = True
    assert live.watching() == walk.name
    path = tmp_path / "live.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    for load_ui in (True, False):                                 # the file's window manager, or the one kept
        bpy.context.window_manager.contact_forecast_live = True
        bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=load_ui)
        assert not bpy.context.window_manager.contact_forecast_live
        assert live.watching() == ""


def test_the_bench_times_live_updates_that_reuse_the_scene_sample(blender, walk):
    from contact_forecast_addon.dev import whole_path_bench

    timed = whole_path_bench.time_live_updates(blender.bpy, blender.api, walk, 60, runs=2)
    assert timed["runs"] == 2 and timed["scene_reused"] == 2 and timed["live_update_s"] > 0
    assert not blender.api.has_forecast(walk)


def test_a_failed_live_forecast_waits_for_the_next_change(blender, walk, live):
    bpy = blender.bpy
    ctx = bpy.context
    ctx.scene.frame_set(1)                                        # no past: a ForecastError
    live.start_live(ctx, walk)
    live.live_update(ctx, now=0.0)
    assert live.live_update(ctx, now=1.0) == "failed"
    assert ctx.scene.contact_forecast.last_failed and "start of the scene" in ctx.scene.contact_forecast.last_summary
    assert live.live_update(ctx, now=2.0) == "unchanged" and live.watching() == walk.name
    ctx.scene.frame_set(60)
    live.live_update(ctx, now=3.0)
    assert live.live_update(ctx, now=4.0) == "forecast"
