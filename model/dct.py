"""Discrete cosine transform along time (paper eq. 3-5; docs/method.md §4).

The orthonormal DCT-II over the whole P+T window, applied as a left matrix multiply along time.
Past sequences are padded by repeating their last frame T times before the transform.
Torch-free: `dct_of_padded` takes numpy arrays and torch tensors alike.
"""
from __future__ import annotations

import numpy as np


def dct_matrix(n: int) -> np.ndarray:
    """[n, n] orthonormal DCT-II: D[k, i] = w_k cos(pi (i + 1/2) k / n), w_0 = sqrt(1/n), else sqrt(2/n)."""
    k = np.arange(n)[:, None]
    i = np.arange(n)[None, :]
    d = np.sqrt(2.0 / n) * np.cos(np.pi * (i + 0.5) * k / n)
    d[0] /= np.sqrt(2.0)
    return d


def idct_matrix(n: int) -> np.ndarray:
    """[n, n] inverse of `dct_matrix(n)` (its transpose, as it is orthonormal)."""
    return dct_matrix(n).T.copy()


def pad_index(past: int, future: int) -> np.ndarray:
    """Frame indices that pad a past window by repeating its last frame: [0..P-1] + [P-1]*T."""
    return np.concatenate([np.arange(past), np.full(future, past - 1)])


def dct_of_padded(dct_l, past):
    """DCT coefficients of a past sequence padded with its last frame, without building the padding.

    dct_l: [L, P+T] rows of the DCT matrix. past: [B, P, F] (time on dim 1). Returns [B, L, F].
    D·[X; x_P repeated] = D[:, :P]·X + (sum of the columns D[:, P:])·x_P. numpy arrays or torch
    tensors (both of one kind, one dtype).
    """
    p = past.shape[1]
    head = dct_l[:, :p]
    tail = dct_l[:, p:].sum(1)
    return head @ past + tail[None, :, None] * past[:, -1:, :]


def padded_dct(dct_l: np.ndarray, past: int) -> np.ndarray:
    """[L, P]: the DCT rows dct_l [L, P+T] acting on a past of P frames padded with its last frame, as
    one matrix (the columns D[:, P:] summed into the last past column): D_pad @ X = `dct_of_padded`."""
    out = np.array(dct_l[:, :past], dtype=np.float64)
    out[:, -1] += np.asarray(dct_l[:, past:], dtype=np.float64).sum(axis=1)
    return out
