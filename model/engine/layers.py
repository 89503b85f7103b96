"""What the numpy networks are made of: checked weights, linear layers with their batch norm folded in,
GRUs, and the facing frame (`model.layers`). float32 throughout.

Linear weights are kept transposed ([in, out]), so a layer is `x @ w + b` on channels-last rows.
"""
from __future__ import annotations

import numpy as np

from ..checkpoint import CheckpointError


class Weights:
    """A checkpoint's arrays (name -> numpy array), handed out by name with their shapes checked.

    Every array must be taken once (`done`): a checkpoint that does not fit its network is refused
    naming the file, as `checkpoint.load_state` refuses it for torch.
    """

    def __init__(self, arrays: dict, path, record: dict | None = None):
        self.arrays = dict(arrays)
        self.path = path
        self.taken: set = set()
        self.missing: list = []
        self.wrong: list = []
        self.record = record          # a dict: every name taken -> its shape (`engine.state_layout`)

    def take(self, name: str, shape: tuple) -> np.ndarray:
        if self.record is not None:
            self.record[name] = tuple(shape)
            return np.zeros(shape)
        arr = self.arrays.get(name)
        self.taken.add(name)
        if arr is None:
            self.missing.append(name)
            return np.zeros(shape, np.float32)
        if tuple(arr.shape) != tuple(shape):
            self.wrong.append(f"{name} {list(arr.shape)} (expected {list(shape)})")
            return np.zeros(shape, np.float32)
        return np.asarray(arr, np.float64)            # folding is done in float64, kept as float32

    def done(self) -> None:
        """Raise CheckpointError for missing, unexpected or wrongly shaped arrays."""
        if self.record is not None:
            return
        unexpected = sorted(k for k in set(self.arrays) - self.taken if not k.endswith(".num_batches_tracked"))
        parts = [f"{what} {', '.join(names[:5])}" for what, names in
                 (("missing", self.missing), ("unexpected", unexpected), ("wrong shapes", self.wrong)) if names]
        if parts:
            raise CheckpointError(f"checkpoint {self.path}: does not fit its network: {'; '.join(parts)}")


def as32(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float32)


def linear(w: Weights, prefix: str, n_in: int, n_out: int, bias: bool = True, batch_norm: str | None = None,
           eps: float = 1e-5, kernel_dims: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(weight [in, out], bias [out]) of a torch Linear (or 1x1 Conv1d / Conv2d: kernel_dims 1 / 2) at
    `prefix`, with the eval-mode BatchNorm at prefix `batch_norm` folded in (`fold`)."""
    weight = w.take(f"{prefix}.weight", (n_out, n_in) + (1,) * kernel_dims).reshape(n_out, n_in)
    b = w.take(f"{prefix}.bias", (n_out,)) if bias else np.zeros(n_out)
    weight, b = fold(weight, b, w, batch_norm, eps)
    return as32(weight.T), b


def fold(weight: np.ndarray, b: np.ndarray, w: Weights, batch_norm: str | None, eps: float):
    """(weight [out, ...] float64, bias [out] float32) with the BatchNorm at `batch_norm` folded in:
    BN(x W^T + b) = x (s W)^T + (b - mean) s + beta, s = gamma / sqrt(var + eps)."""
    n_out = b.shape[0]
    if batch_norm is not None:
        if w.record is not None:                      # torch's BatchNorm also keeps a step count
            w.record[f"{batch_norm}.num_batches_tracked"] = ()
        scale = w.take(f"{batch_norm}.weight", (n_out,)) / np.sqrt(w.take(f"{batch_norm}.running_var", (n_out,)) + eps)
        b = (b - w.take(f"{batch_norm}.running_mean", (n_out,))) * scale + w.take(f"{batch_norm}.bias", (n_out,))
        weight = weight * scale.reshape((n_out,) + (1,) * (weight.ndim - 1))
    return weight, as32(b)


def sigmoid(x: np.ndarray) -> np.ndarray:
    """1 / (1 + e^-x), written with tanh so that large |x| does not overflow."""
    x = np.tanh(np.float32(0.5) * x)
    x += np.float32(1.0)
    x *= np.float32(0.5)
    return x


class GRU:
    """A one-layer torch GRU (or GRUCell, `cell=True`) at `prefix`; gates ordered (r, z, n)."""

    def __init__(self, w: Weights, prefix: str, n_in: int, hidden: int, cell: bool = False):
        tag = "" if cell else "_l0"
        self.hidden = hidden
        self.w_ih = as32(w.take(f"{prefix}.weight_ih{tag}", (3 * hidden, n_in)).T)
        self.w_hh = as32(w.take(f"{prefix}.weight_hh{tag}", (3 * hidden, hidden)).T)
        self.b_ih = as32(w.take(f"{prefix}.bias_ih{tag}", (3 * hidden,)))
        self.b_hh = as32(w.take(f"{prefix}.bias_hh{tag}", (3 * hidden,)))

    def step(self, gi: np.ndarray, h: np.ndarray, gh: np.ndarray | None = None) -> np.ndarray:
        """One step from input gates gi = x W_ih^T + b_ih [B, 3H] and state h [B, H] (gh: h's gates,
        when already known) -> the next state [B, H]."""
        if gh is None:
            gh = h @ self.w_hh + self.b_hh
        n = self.hidden
        rz = sigmoid(gi[:, :2 * n] + gh[:, :2 * n])       # both gates in one pass
        new = np.tanh(gi[:, 2 * n:] + rz[:, :n] * gh[:, 2 * n:])
        return new + rz[:, n:] * (h - new)                # (1 - z) n + z h

    def last_state(self, x: np.ndarray) -> np.ndarray:
        """x [B, S, in] from a zero state -> the state after the last step [B, H] (torch's h_n[0])."""
        gates = x @ self.w_ih + self.b_ih                 # every step's input gates in one product
        h = np.zeros((x.shape[0], self.hidden), np.float32)
        for t in range(x.shape[1]):
            h = self.step(gates[:, t], h)
        return h


def facing_turn(pose: np.ndarray, hips) -> np.ndarray:
    """[B, 3, 3] rotations about +z turning each window's last left-minus-right hip vector onto +x
    (`model.layers.facing_turn`). pose [B, P, J*3]."""
    last = pose[:, -1].reshape(pose.shape[0], -1, 3)
    across = last[:, hips[0], :2] - last[:, hips[1], :2]
    yaw = np.arctan2(across[:, 1], across[:, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    zero, one = np.zeros_like(yaw), np.ones_like(yaw)
    return np.stack([np.stack([c, s, zero], -1), np.stack([-s, c, zero], -1), np.stack([zero, zero, one], -1)], 1)


def turn_points(x: np.ndarray, turn: np.ndarray) -> np.ndarray:
    """Apply [B, 3, 3] rotations to [B, ..., 3k] coordinates (k points per row, xyz each)."""
    pts = x.reshape(x.shape[0], -1, 3)
    return (pts @ turn.transpose(0, 2, 1)).reshape(x.shape)
