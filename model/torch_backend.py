"""The forecaster's two stages on PyTorch (CPU, CUDA or Apple MPS): imported only for backend "torch",
or to turn networks of one backend into the other's."""
from __future__ import annotations

import time

import numpy as np
import torch

from .checkpoint import CheckpointError, CheckpointMeta, load_state
from .configs import ContactNetConfig, MotionNetConfig
from .contact import contact_maps, contact_points
from .contact_net import ContactNet
from .motion_net import MotionNet


def torch_device(device: str = "auto") -> torch.device:
    """'auto' takes CUDA, then Apple MPS, then the CPU."""
    mps = getattr(torch.backends, "mps", None)
    if device == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda")
        if mps is not None and mps.is_available():
            return torch.device("mps")
        return torch.device("cpu")
    if device not in ("cpu", "cuda", "mps"):
        raise ValueError(f"unknown device {device!r}; use auto, cpu, cuda or mps")
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' was asked for, but this PyTorch build sees no CUDA GPU")
    if device == "mps" and not (mps is not None and mps.is_available()):
        raise ValueError("device 'mps' was asked for, but Apple MPS is not available here")
    return torch.device(device)


def torch_network(meta: CheckpointMeta, arrays: dict, path) -> torch.nn.Module:
    """The torch network a checkpoint describes, its arrays loaded, in eval mode."""
    try:
        net = (ContactNet(ContactNetConfig.from_dict(meta.config)) if meta.stage == "contact"
               else MotionNet(MotionNetConfig.from_dict(meta.config)))
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"checkpoint {path}: its config cannot build a network ({e})") from None
    load_state(net, {k: torch.from_numpy(np.array(v)) for k, v in arrays.items()}, path)
    return net.eval()


def torch_twin(net) -> torch.nn.Module:
    """A torch network (returned as it is) or a numpy one (`model.engine`) rebuilt in torch from its arrays."""
    if isinstance(net, torch.nn.Module):
        return net
    stage = "contact" if isinstance(net.config, ContactNetConfig) else "motion"
    meta = CheckpointMeta(stage=stage, config=net.config.to_dict(), skeleton="")
    return torch_network(meta, net.state, "<in memory>")


def numpy_state(module: torch.nn.Module) -> dict:
    """A torch network's state as numpy arrays (what `model.engine` builds from)."""
    return {k: v.detach().cpu().numpy() for k, v in module.state_dict().items()}


class TorchRunner:
    """The forecaster's two stages on torch networks: numpy in, numpy out, tensors on `device` between."""

    name = "torch"

    def __init__(self, contact_net, motion_net, device: torch.device, seed: int = 0):
        self.device = device
        self.seed = seed
        self.contact_net = torch_twin(contact_net).to(device).eval() if contact_net is not None else None
        self.motion_net = torch_twin(motion_net).to(device).eval()

    @torch.inference_mode()
    def contacts(self, pose: np.ndarray, past: np.ndarray, points: np.ndarray, net_points: np.ndarray,
                 sigma: float, eps: float, timings: dict) -> tuple[np.ndarray, np.ndarray]:
        """As `model.engine.NumpyRunner.contacts`."""
        dev = self.device
        t0 = time.perf_counter()
        net_pts = torch.from_numpy(net_points).to(dev)
        past_maps = contact_maps(torch.from_numpy(past).to(dev), net_pts, sigma)
        timings["contact_maps"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        torch.manual_seed(self.seed)
        n = points.shape[1]
        maps = self.contact_net(torch.from_numpy(pose).to(dev), net_pts, past_maps, future_only=True)[..., :n]
        cont = contact_points(maps, net_pts[:, :n], eps)
        maps, cont = maps.float().cpu().numpy(), cont.float().cpu().numpy()
        timings["contact_net"] = time.perf_counter() - t1
        return maps, cont

    @torch.inference_mode()
    def motion(self, pose: np.ndarray, contacts: np.ndarray) -> np.ndarray:
        """As `model.engine.NumpyRunner.motion`."""
        cont = torch.from_numpy(contacts).to(self.device) if self.motion_net.config.use_contact else None
        y, _ = self.motion_net(torch.from_numpy(pose).to(self.device), cont)
        return y.float().cpu().numpy()
