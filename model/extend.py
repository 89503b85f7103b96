"""Forecasts longer than the networks' own T frames: each block's forecast is the next block's past.

Block k + 1 reads the last P frames of the past and the blocks before it, with scene points sampled
around the root at its last frame (the character has moved on), and its start is joined to block k
without a jump: the offset between where block k's last velocity would put the first frame and where
block k + 1 puts it fades out over the seam's first `blend` frames (a smoothstep), so positions and
speeds run on across the seam. The error grows with the blocks: `python -m model.extend_eval`
measures how much, on the synthetic test split and on the real clips long enough (README).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

MAX_SECONDS = 20.0
SEAM_FRAMES = 10


@dataclass
class LongForecast:
    """An extended forecast, world space, batched [B, ...] like Forecast.forecast_batch's."""
    joints: np.ndarray                  # [B, F, J, 3]
    contact_points: np.ndarray          # [B, F, J, 4]
    blocks: list = field(default_factory=list)     # per block: (scene points [B, N, 3], maps [B, T, J, N])
    seconds: list = field(default_factory=list)    # per block: seconds (sampling and networks)
    timings: dict = field(default_factory=dict)    # the networks' steps, seconds summed over the blocks
    warnings: list = field(default_factory=list)


def blocks_for(frames: int, future: int) -> int:
    return max(1, -(-int(frames) // int(future)))


def seam_blend(before: np.ndarray, block: np.ndarray, frames: int = SEAM_FRAMES) -> np.ndarray:
    """block [B, T, J, 3] moved to continue before [B, >=2, J, 3]: the jump from the last velocity's
    next position to the block's first frame fades out over `frames` frames."""
    expected = 2.0 * before[:, -1] - before[:, -2]
    offset = expected - block[:, 0]
    s = np.clip(np.arange(block.shape[1]) / max(1, frames), 0.0, 1.0)
    fade = 1.0 - s * s * (3.0 - 2.0 * s)
    return block + fade[None, :, None, None] * offset[:, None]


def extend_steps(forecaster, past_joints: np.ndarray, points_near, frames: int, blend: int = SEAM_FRAMES):
    """A generator of (blocks done, blocks) that returns the LongForecast of `frames` future frames.
    past_joints [B, P, J, 3] metres; points_near(roots [B, 3]) -> scene points [B, N, 3] around them."""
    meta = forecaster.meta
    root = forecaster.skeleton.root
    if not 1 <= frames <= MAX_SECONDS * meta.fps + 1e-6:
        raise ValueError(f"an extended forecast is 1 to {MAX_SECONDS * meta.fps:g} frames ({MAX_SECONDS:g} s); "
                         f"{frames} were asked for")
    count = blocks_for(frames, meta.future)
    history = np.asarray(past_joints, np.float64)
    joints, contacts, out = [], [], LongForecast(np.zeros(0), np.zeros(0))
    for k in range(count):
        t0 = time.perf_counter()
        past = history[:, -meta.past:]
        points = np.asarray(points_near(past[:, -1, root]), np.float64)
        got = forecaster.forecast_batch(past, points)
        block = got.joints.astype(np.float64)
        if k:
            block = seam_blend(history[:, -2:], block, blend)
        joints.append(block)
        contacts.append(got.contact_points)
        out.blocks.append((points, got.contact_maps))
        out.warnings.extend(w for w in got.warnings if w not in out.warnings)
        for step, seconds in got.timings.items():
            out.timings[step] = out.timings.get(step, 0.0) + seconds
        history = np.concatenate([history, block], axis=1)
        out.seconds.append(time.perf_counter() - t0)
        if k + 1 < count:
            yield k + 1, count
    out.joints = np.concatenate(joints, axis=1)[:, :frames]
    out.contact_points = np.concatenate(contacts, axis=1)[:, :frames]
    return out


def extend_forecast(forecaster, past_joints, points_near, frames: int, blend: int = SEAM_FRAMES) -> LongForecast:
    """`extend_steps` run to the end."""
    steps = extend_steps(forecaster, past_joints, points_near, frames, blend)
    while True:
        try:
            next(steps)
        except StopIteration as done:
            return done.value
