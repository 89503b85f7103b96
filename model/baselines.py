"""Deterministic baselines behind the forecaster's interface (docs/method.md §7).

They predict joints only; their contact maps and points are those of the predicted joints against
the scene (for zero velocity: the last past contact map repeated, the stage-1 baseline).
"""
from __future__ import annotations

import numpy as np
import torch

from .contact import ContactSpec, contact_maps, contact_points
from .forecaster import Forecast
from .skeleton import Skeleton


class Baseline:
    """A forecaster without learning: subclasses implement `predict_joints`."""

    name = "baseline"

    def __init__(self, skeleton: Skeleton, future: int = 60, fps: float = 30.0,
                 contact: ContactSpec = ContactSpec()):
        self.skeleton, self.future, self.fps, self.contact = skeleton, future, fps, contact

    def predict_joints(self, past: np.ndarray) -> np.ndarray:
        """past [B, P, J, 3] → future [B, T, J, 3]."""
        raise NotImplementedError

    def forecast(self, past_joints: np.ndarray, scene_points: np.ndarray) -> Forecast:
        out = self.forecast_batch(np.asarray(past_joints)[None], np.asarray(scene_points)[None])
        return Forecast(out.joints[0], out.contact_maps[0], out.contact_points[0])

    def forecast_batch(self, past_joints: np.ndarray, scene_points: np.ndarray) -> Forecast:
        past = np.asarray(past_joints, np.float32)
        self.skeleton.check(past.shape, "past joints")
        fut = self.predict_joints(past).astype(np.float32)
        pts = torch.from_numpy(np.asarray(scene_points, np.float32))
        if pts.shape[1] == 0:
            b, t, j, _ = fut.shape
            return Forecast(fut, np.zeros((b, t, j, 0), np.float32), np.zeros((b, t, j, 4), np.float32))
        maps = contact_maps(torch.from_numpy(fut), pts, self.contact.sigma)
        return Forecast(fut, maps.numpy(), contact_points(maps, pts, self.contact.eps).numpy())


class ZeroVelocity(Baseline):
    """Repeat the last observed pose."""
    name = "zero_velocity"

    def predict_joints(self, past):
        return np.repeat(past[:, -1:], self.future, axis=1)


class ConstantVelocity(Baseline):
    """Move the last pose with the root's mean velocity over the last `k` frames."""
    name = "constant_velocity"

    def __init__(self, skeleton, k: int = 5, **kw):
        super().__init__(skeleton, **kw)
        self.k = k

    def root_velocity(self, past):
        """[B, 3] metres per frame."""
        r = past[:, -self.k - 1:, self.skeleton.root]
        return (r[:, -1] - r[:, 0]) / (r.shape[1] - 1)

    def displacement(self, t):
        """[T] frames of travel at unit velocity for future frames t = 1..T."""
        return t

    def predict_joints(self, past):
        v = self.root_velocity(past)
        t = np.arange(1, self.future + 1, dtype=np.float32)
        step = self.displacement(t)[None, :, None] * v[:, None, :]        # [B, T, 3]
        return past[:, -1:] + step[:, :, None, :]


class DampedConstantVelocity(ConstantVelocity):
    """Constant velocity decaying as exp(-t / tau): people slow down, stop and sit."""
    name = "damped_constant_velocity"

    def __init__(self, skeleton, k: int = 5, tau: float = 1.0, **kw):
        super().__init__(skeleton, k=k, **kw)
        self.tau = tau

    def displacement(self, t):
        tau = self.tau * self.fps                                          # in frames
        return tau * (1.0 - np.exp(-t / tau))

