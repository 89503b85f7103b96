"""Scene frames ↔ model frames: which scene frames the past window samples, how many scene frames a
forecast lasts, and forecasts resampled from the model's rate to the scene's (numpy only)."""
from __future__ import annotations

import numpy as np


def past_frames(frame: int, scene_fps: float, model_fps: float, count: int, first_frame: int
                ) -> tuple[np.ndarray, int]:
    """Scene frames (fractional) of the `count` model frames ending at `frame`, and how many of them
    fall before `first_frame` (they are clamped to it: padding with the first pose)."""
    step = scene_fps / model_fps
    frames = frame - (count - 1 - np.arange(count)) * step
    before = int(np.sum(frames < first_frame - 1e-6))
    return np.maximum(frames, first_frame), before


def forecast_frame_count(frames: int, scene_fps: float, model_fps: float) -> int:
    """How many scene frames `frames` model frames last (at least one)."""
    return max(1, int(np.floor(frames * scene_fps / model_fps + 1e-6)))


def resample_forecast(last: np.ndarray, forecast: np.ndarray, model_fps: float, scene_fps: float,
                      count: int) -> np.ndarray:
    """Forecast values [T, ...] at model frames 1..T after `last` [...] (model frame 0) → values at
    scene frames 1..count, linearly interpolated in time."""
    series = np.concatenate([np.asarray(last, float)[None], forecast], 0)
    t_model = np.arange(len(series)) / model_fps
    t_scene = np.arange(1, count + 1) / scene_fps
    flat = series.reshape(len(series), -1)
    out = np.stack([np.interp(t_scene, t_model, flat[:, i]) for i in range(flat.shape[1])], -1)
    return out.reshape((count,) + series.shape[1:])


def resample_nearest(values: np.ndarray, model_fps: float, scene_fps: float, count: int) -> np.ndarray:
    """Values [T, ...] at model frames 1..T → the nearest model frame for scene frames 1..count."""
    idx = np.rint(np.arange(1, count + 1) * model_fps / scene_fps).astype(int) - 1
    return values[np.clip(idx, 0, len(values) - 1)]
