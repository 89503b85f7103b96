"""Extend (settings.extend): forecasts past the networks' two seconds, keyed and cleared in real bpy."""
from __future__ import annotations

import numpy as np


def _names(bpy) -> dict:
    return {kind: sorted(x.name for x in getattr(bpy.data, kind))
            for kind in ("objects", "actions", "meshes", "collections", "node_groups", "materials")}


def test_extend_to_six_seconds_keys_180_frames_without_a_jump_and_clear_removes_all_of_it(blender, walk):
    bpy, api = blender.bpy, blender.api
    ctx = bpy.context
    before = _names(bpy)
    result = api.forecast(ctx, walk, settings=api.ForecastSettings(extend=True, extend_to=6.0))
    assert result.network_joints.shape == (180, 22, 3) and len(result.frames) == 180
    assert walk["contact_forecast"]["end"] == 60 + 180
    assert len(result.timings["blocks"]) == 3
    assert result.contact_maps.shape == (180, 22, len(result.scene_points))
    joints = np.concatenate([result.past_joints[-1:], result.joints])      # the keyed joints, from frame 60
    speed = np.linalg.norm(np.diff(joints, axis=0), axis=-1)                 # speed[k]: frame 60 + k → 61 + k
    for seam in (60, 120):                                                   # into the first frame of block 2, 3
        around = np.concatenate([speed[seam - 5:seam - 1], speed[seam + 1:seam + 5]])
        assert np.all(speed[seam] <= around.max(0) * 1.2 + 2e-3), seam
    api.clear(ctx, walk)
    assert _names(bpy) == before
    assert "contact_forecast" not in walk


def test_the_extend_button_is_the_forecast_operator_with_extend_on(blender, walk):
    bpy = blender.bpy
    panel = bpy.context.scene.contact_forecast
    panel.extend_to = 4.0
    assert bpy.ops.contact_forecast.forecast(armature=walk.name, extend=True) == {'FINISHED'}
    assert walk["contact_forecast"]["end"] == 60 + 120
    assert "2 blocks" in panel.last_timings


def test_the_bench_times_extend_against_one_forecast(blender, walk):
    from contact_forecast_addon.dev import whole_path_bench

    timed = whole_path_bench.time_extend(blender.bpy, blender.api, walk, 60, seconds=4.0, runs=1)
    assert timed["ratio"] > 0 and len(timed["blocks_s"]) == 2
    assert not blender.api.has_forecast(walk)
