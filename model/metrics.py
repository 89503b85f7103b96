"""The paper's metrics (docs/method.md §7): path error and pose error, in mm.

Path error: L2 error of the root joint. Pose error: mean L2 error of the other joints, each
relative to its own frame's root. Reported at 0.5/1.0/1.5/2.0 s (future frames 15/30/45/60, 0-based
14/29/44/59 at 30 fps) and as the mean over all future frames.
"""
from __future__ import annotations

import numpy as np

HORIZONS_S = (0.5, 1.0, 1.5, 2.0)


def path_error(pred: np.ndarray, true: np.ndarray, root: int) -> np.ndarray:
    """pred, true: [B, T, J, 3] metres → [B, T] root L2 error in mm."""
    return 1000.0 * np.linalg.norm(pred[:, :, root] - true[:, :, root], axis=-1)


def pose_error(pred: np.ndarray, true: np.ndarray, root: int) -> np.ndarray:
    """pred, true: [B, T, J, 3] metres → [B, T] mean root-relative L2 error of non-root joints, mm."""
    others = [j for j in range(pred.shape[2]) if j != root]
    pl = pred[:, :, others] - pred[:, :, root:root + 1]
    tl = true[:, :, others] - true[:, :, root:root + 1]
    return 1000.0 * np.linalg.norm(pl - tl, axis=-1).mean(axis=-1)


def at_horizons(per_frame: np.ndarray, fps: float = 30.0) -> dict[str, float]:
    """per_frame: [T] (already averaged over samples) → {"0.5s": …, "1.0s": …, …, "mean": …}."""
    return {name: float(v[0]) for name, v in horizon_columns(np.asarray(per_frame)[None], fps).items()}


def error_table(pred: np.ndarray, true: np.ndarray, root: int, fps: float = 30.0) -> dict:
    """{"path": {...}, "pose": {...}} for a batch of forecasts [B, T, J, 3]."""
    return {"path": at_horizons(path_error(pred, true, root).mean(0), fps),
            "pose": at_horizons(pose_error(pred, true, root).mean(0), fps)}


def horizon_columns(per_window: np.ndarray, fps: float = 30.0) -> dict[str, np.ndarray]:
    """per_window: [W, T] errors → the value at each horizon that fits in T frames and the mean, per
    window: {"0.5s": [W], …, "mean": [W]} (`at_horizons` is its one-row case)."""
    out = {}
    for s in HORIZONS_S:
        i = int(round(s * fps)) - 1
        if i < per_window.shape[1]:
            out[f"{s:.1f}s"] = per_window[:, i]
    out["mean"] = per_window.mean(axis=1)
    return out


def bootstrap_intervals(per_window: np.ndarray, clusters: np.ndarray, fps: float = 30.0, draws: int = 2000,
                        level: float = 0.95, seed: int = 0) -> dict[str, list[float]]:
    """95 % intervals of the `at_horizons` means by the cluster bootstrap: whole clips (`clusters`, one id
    per window) are drawn with replacement, since overlapping windows of one clip are not independent.
    per_window [W, T] → {"0.5s": [lo, hi], …, "mean": [lo, hi]}; NaN bounds from fewer than two clips."""
    cols = horizon_columns(per_window, fps)
    ids, inverse = np.unique(np.asarray(clusters), return_inverse=True)
    if len(ids) < 2:
        return {name: [float("nan"), float("nan")] for name in cols}
    values = np.stack(list(cols.values()), 1)                                  # [W, K]
    sums = np.zeros((len(ids), values.shape[1]))
    np.add.at(sums, inverse, values)
    counts = np.bincount(inverse, minlength=len(ids)).astype(float)           # [C]
    rng = np.random.default_rng(seed)
    weights = rng.multinomial(len(ids), np.full(len(ids), 1.0 / len(ids)), size=draws).astype(float)  # [D, C]
    means = (weights @ sums) / np.maximum(weights @ counts, 1.0)[:, None]    # [D, K]
    lo, hi = np.percentile(means, [50 * (1 - level), 50 * (1 + level)], axis=0)
    return {name: [float(a), float(b)] for name, a, b in zip(cols, lo, hi)}
