"""Epochs drawn from several data sets in set shares (model/data/mixing.py)."""
from __future__ import annotations

import numpy as np
import pytest

from model.data.mixing import Mixed


class Items:
    """A stand-in training set of plain numbers (Mixed only needs len, getitem and set_epoch)."""

    def __init__(self, n):
        self.n, self.epochs, self.skeleton = n, [], "smplx22"

    def __len__(self):
        return self.n

    def __getitem__(self, k):
        return k

    def set_epoch(self, e):
        self.epochs.append(e)


def test_each_set_fills_its_share_of_an_epoch_and_a_small_set_repeats_in_whole_rounds():
    items = Items(110)
    source = np.r_[np.zeros(100, int), np.ones(10, int)]
    mixed = Mixed(items, source, (0.5, 0.5), seed=3)
    assert len(mixed) == 110 and mixed.skeleton == "smplx22"
    drawn = np.array([mixed[k] for k in range(len(mixed))])
    big, small = drawn[drawn < 100], drawn[drawn >= 100]
    assert len(big) == 55 and len(small) == 55 and len(np.unique(big)) == 55
    counts = np.bincount(small - 100)
    assert counts.min() >= 5 and counts.max() <= 6                       # 5 whole rounds and a part
    mixed.set_epoch(1)
    again = np.array([mixed[k] for k in range(len(mixed))])
    assert items.epochs == [0, 1] and not np.array_equal(np.sort(again[again < 100]), np.sort(big))
    mixed.set_epoch(0)
    assert np.array_equal([mixed[k] for k in range(len(mixed))], drawn)


def test_an_epoch_of_a_set_length_keeps_the_shares():
    source = np.r_[np.zeros(100, int), np.ones(10, int)]
    mixed = Mixed(Items(110), source, (0.75, 0.25), length=40)
    drawn = np.array([mixed[k] for k in range(len(mixed))])
    assert len(mixed) == 40 and (drawn < 100).sum() == 30 and len(np.unique(drawn)) == 40


def test_a_zero_share_leaves_a_set_out_and_bad_shares_are_refused():
    source = np.r_[np.zeros(8, int), np.ones(4, int)]
    mixed = Mixed(Items(12), source, (1.0, 0.0))
    assert all(mixed[k] < 8 for k in range(len(mixed)))
    with pytest.raises(ValueError, match="one non-negative number per set"):
        Mixed(Items(12), source, (1.0,))
    with pytest.raises(ValueError, match="source labels"):
        Mixed(Items(12), source[:5], (0.5, 0.5))
    with pytest.raises(ValueError, match="no windows"):
        Mixed(Items(12), np.zeros(12, int), (0.5, 0.5))
