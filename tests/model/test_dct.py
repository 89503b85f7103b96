import math

import numpy as np
import torch

from model.dct import dct_matrix, dct_of_padded, idct_matrix, pad_index


def test_dct_matrix_matches_equation_3_computed_by_a_loop():
    n = 90
    d = dct_matrix(n)
    for k in (0, 1, 7, 59, 89):
        for i in (0, 3, 44, 89):
            w = math.sqrt(1 / n) if k == 0 else math.sqrt(2 / n)
            assert abs(d[k, i] - w * math.cos(math.pi * (i + 0.5) * k / n)) < 1e-12


def test_dct_then_inverse_dct_is_the_identity():
    n = 90
    x = np.random.default_rng(0).normal(size=(n, 5))
    assert np.allclose(idct_matrix(n) @ (dct_matrix(n) @ x), x, atol=1e-10)
    assert np.allclose(dct_matrix(n) @ idct_matrix(n), np.eye(n), atol=1e-12)


def test_pad_index_repeats_the_last_past_frame():
    idx = pad_index(30, 60)
    assert idx.shape == (90,)
    assert list(idx[:30]) == list(range(30)) and set(idx[30:]) == {29}


def test_dct_of_padded_equals_dct_of_the_materialised_padding():
    dl = torch.tensor(dct_matrix(90)[:20], dtype=torch.float64)
    past = torch.randn(3, 30, 7, dtype=torch.float64)
    padded = past[:, torch.from_numpy(pad_index(30, 60))]
    want = torch.einsum("lt,btf->blf", dl, padded)
    assert torch.allclose(dct_of_padded(dl, past), want, atol=1e-12)


def test_a_constant_sequence_has_only_a_dc_coefficient():
    dl = torch.tensor(dct_matrix(90), dtype=torch.float64)
    past = torch.full((1, 30, 1), 2.0, dtype=torch.float64)
    coef = dct_of_padded(dl, past)[0, :, 0]
    assert abs(coef[0] - 2.0 * math.sqrt(90)) < 1e-9
    assert coef[1:].abs().max() < 1e-9
