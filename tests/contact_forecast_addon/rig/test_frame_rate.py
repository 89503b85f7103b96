"""Scene frames ↔ model frames (rig/frame_rate.py, numpy only)."""
from __future__ import annotations

import numpy as np

from addon_source import addon_module

rt = addon_module("rig.frame_rate")


def test_past_frames_resample_a_24_fps_scene_and_count_the_padding():
    frames, before = rt.past_frames(frame=20, scene_fps=24.0, model_fps=30.0, count=30, first_frame=1)
    assert frames[-1] == 20 and np.allclose(np.diff(frames[-5:]), 0.8)
    assert before == 6 and (frames >= 1).all()
    frames, before = rt.past_frames(100, 30000 / 1001, 30.0, 30, 1)
    assert np.allclose(np.diff(frames), 0.999000999) and before == 0

def test_resampling_a_linear_motion_keeps_it_linear_at_the_scene_rate():
    t = np.arange(1, 61) / 30.0
    forecast = np.stack([t * 1.5, 0 * t, 0 * t], -1)[:, None, :]     # 1.5 m/s along X
    out = rt.resample_forecast(np.zeros((1, 3)), forecast, 30.0, 24.0, 48)
    assert np.allclose(out[:, 0, 0], np.arange(1, 49) / 24.0 * 1.5)
    assert rt.forecast_frame_count(60, 24.0, 30.0) == 48
    assert rt.forecast_frame_count(60, 30000 / 1001, 30.0) == 59
