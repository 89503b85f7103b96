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
    out = {}
    for s in HORIZONS_S:
        i = int(round(s * fps)) - 1
        if i < len(per_frame):
            out[f"{s:.1f}s"] = float(per_frame[i])
    out["mean"] = float(np.mean(per_frame))
    return out


def error_table(pred: np.ndarray, true: np.ndarray, root: int, fps: float = 30.0) -> dict:
    """{"path": {...}, "pose": {...}} for a batch of forecasts [B, T, J, 3]."""
    return {"path": at_horizons(path_error(pred, true, root).mean(0), fps),
            "pose": at_horizons(pose_error(pred, true, root).mean(0), fps)}
