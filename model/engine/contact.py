"""Contact maps and contact points (paper eq. 1-2) in numpy, as `model.contact` computes them in torch,
and the stage-1 input (the DCT of the padded past maps, eq. 3-5) without the past maps in memory."""
from __future__ import annotations

import numpy as np

# Contact values below exp(-46) ~ 1e-20 are 0 here (torch, `model.contact`: clamped at exp(-80) ~ 2e-35):
# OpenBLAS multiplies such inputs into denormal products, which took the contact net from 221 to 329 ms.
FLUSH_EXPONENT = -46.0
BLOCK = 256              # scene points per block: a block's maps stay in the CPU cache


def _sides(joints: np.ndarray, points: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """joints [F, 3], points [N, 3] -> (a [F, 5], b [5, N]) with a @ b = -|x - s|^2 / (2 sigma^2):
    the expansion -(|x|^2 - 2 x.s + |s|^2) / (2 sigma^2) as one matrix product (what torch.cdist does too)."""
    x, s = joints.astype(np.float64), points.astype(np.float64)
    scale = -0.5 / (sigma * sigma)
    a = np.concatenate([-2 * scale * x, scale * np.square(x).sum(1, keepdims=True), np.full((len(x), 1), scale)], 1)
    b = np.concatenate([s.T, np.ones((1, len(s))), np.square(s).sum(1)[None]], 0)
    return a.astype(np.float32), b.astype(np.float32)


def _values(exponents: np.ndarray) -> np.ndarray:
    """exp of the exponents, in place; 0 below FLUSH_EXPONENT (exp(FLUSH_EXPONENT) taken off every value,
    which changes no value above 1e-12 in float32)."""
    np.maximum(exponents, np.float32(FLUSH_EXPONENT), out=exponents)
    np.exp(exponents, out=exponents)
    exponents -= np.exp(np.float32(FLUSH_EXPONENT))
    return exponents


def contact_maps(joints: np.ndarray, points: np.ndarray, sigma: float) -> np.ndarray:
    """joints [B, F, J, 3], points [B, N, 3] -> [B, F, J, N] = exp(-|x - S|^2 / (2 sigma^2)), float32."""
    b, f, j, _ = joints.shape
    out = np.empty((b, f * j, points.shape[1]), np.float32)
    for i in range(b):
        left, right = _sides(joints[i].reshape(f * j, 3), points[i], sigma)
        _values(np.matmul(left, right, out=out[i]))
    return out.reshape(b, f, j, -1)


def past_coefficients(joints: np.ndarray, points: np.ndarray, sigma: float, dct_past: np.ndarray,
                      out: np.ndarray | None = None) -> np.ndarray:
    """The contact network's input, eq. 3-5: the DCT of the past maps padded with their last frame.

    joints [P, J, 3], points [N, 3], dct_past [L, P] (`dct.padded_dct`) -> [L*J, N], channel l*J + j
    (into `out` when given). Block by block of scene points, so the [P, J, N] maps never leave the cache.
    """
    p, j, _ = joints.shape
    n = points.shape[0]
    left, right = _sides(joints.reshape(p * j, 3), points, sigma)
    out = (np.empty((dct_past.shape[0] * j, n), np.float32) if out is None else out).reshape(-1, j, n)
    for s in range(0, n, BLOCK):
        maps = _values(left @ right[:, s:s + BLOCK])                        # [P*J, n_b]
        out[:, :, s:s + BLOCK] = (dct_past @ maps.reshape(p, -1)).reshape(-1, j, maps.shape[1])
    return out.reshape(-1, n)


def contact_points(maps: np.ndarray, points: np.ndarray, eps: float) -> np.ndarray:
    """maps [B, F, J, N], points [B, N, 3] -> [B, F, J, 4] = [q, flag]: the scene point of the largest
    value, flagged where that value exceeds eps, zeros elsewhere (`model.contact.contact_points`)."""
    idx = maps.argmax(axis=-1)                                          # [B, F, J]
    value = np.take_along_axis(maps, idx[..., None], axis=-1)[..., 0]
    q = points[np.arange(maps.shape[0])[:, None, None], idx]
    flag = (value > eps).astype(np.float32)
    return np.concatenate([q * flag[..., None], flag[..., None]], axis=-1).astype(np.float32)
