"""The numpy inference engine: the shipped networks without PyTorch (docs/method.md §11).

The same safetensors checkpoints, read with `model.checkpoint.read_arrays`, run the forward of
`model.contact_net` and `model.motion_net` (the w/o-contact ablation too) in float32 numpy, batch norm
folded into the layers before it at load time. The `paper` contact network is refused: its R = 32
voxel grids are PyTorch's work (`contact_net.numpy_problem`).
"""
from __future__ import annotations

import time

import numpy as np

from ..checkpoint import CheckpointError, CheckpointMeta
from ..configs import ContactNetConfig, MotionNetConfig
from . import threads  # noqa: F401  (engine.threads.set_blas_threads)
from .contact import contact_points, past_coefficients
from .contact_net import ContactNet, numpy_problem
from .layers import Weights
from .motion_net import MotionNet

__all__ = ["ContactNet", "MotionNet", "NumpyRunner", "build_network", "numpy_problem", "state_layout"]


def build_network(meta: CheckpointMeta, arrays: dict, path) -> ContactNet | MotionNet:
    """The numpy network a checkpoint describes, with its arrays (CheckpointError when they do not fit)."""
    try:
        config = (ContactNetConfig if meta.stage == "contact" else MotionNetConfig).from_dict(meta.config)
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"checkpoint {path}: its config cannot build a network ({e})") from None
    return (ContactNet if meta.stage == "contact" else MotionNet)(config, arrays, path)


def state_layout(config: ContactNetConfig | MotionNetConfig) -> dict:
    """The arrays a checkpoint of this config holds, name -> shape, as torch's state_dict names them
    (BatchNorm step counts included, shape ()): to write checkpoints without torch."""
    record: dict = {}
    weights = Weights({}, "<layout>", record=record)
    if isinstance(config, ContactNetConfig):
        ContactNet(config, weights)
    else:
        MotionNet(config, weights)
    return record


class NumpyRunner:
    """The forecaster's two stages on the numpy networks: numpy in, numpy out (float32)."""

    name = "numpy"

    def __init__(self, contact_net: ContactNet | None, motion_net: MotionNet):
        self.contact_net = contact_net
        self.motion_net = motion_net

    def contacts(self, pose: np.ndarray, past: np.ndarray, points: np.ndarray, net_points: np.ndarray,
                 sigma: float, eps: float, timings: dict) -> tuple[np.ndarray, np.ndarray]:
        """pose [B, P, J*3], past joints [B, P, J, 3], the given points [B, N, 3] and the network's
        (topped up to its N) [B, N', 3] -> (future maps [B, T, J, N], contact points [B, T, J, 4])."""
        net = self.contact_net
        t0 = time.perf_counter()
        coeffs = np.empty((len(past), net.dct_past.shape[0] * past.shape[2], net_points.shape[1]), np.float32)
        for i in range(len(past)):
            past_coefficients(past[i], net_points[i], sigma, net.dct_past, out=coeffs[i])
        timings["contact_maps"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        maps = net.from_coefficients(pose, net_points, coeffs, future_only=True, keep=points.shape[1])
        cont = contact_points(maps, points, eps)
        timings["contact_net"] = time.perf_counter() - t1
        return maps, cont

    def motion(self, pose: np.ndarray, contacts: np.ndarray) -> np.ndarray:
        """pose [B, P, J*3], contacts [B, T, J, 4] -> future poses [B, T, J*3] (`skeleton.to_model_pose`)."""
        return self.motion_net(pose, contacts if self.motion_net.config.use_contact else None)[0]
