"""A training epoch drawn from several data sets in set shares: neither the synthetic world nor the
real clips dominates because one of them happens to have more windows.

Each epoch, set f contributes round(share_f x the epoch's length) of its windows, drawn without
repeats while it has enough (whole shuffled rounds of it, then a partial one, when it has fewer),
reproducibly from (seed, epoch). The epoch's length is the total number of windows, or `length`.
"""
from __future__ import annotations

import numpy as np
import torch


class Mixed(torch.utils.data.Dataset):
    def __init__(self, dataset, source: np.ndarray, shares, seed: int = 0, length: int = 0):
        """dataset: any training set with set_epoch; source [len(dataset)] the set of each item (0..S-1);
        shares [S] the part of an epoch each set fills (normalised to sum to 1); length: windows per
        epoch (0: len(dataset))."""
        source = np.asarray(source, int)
        shares = np.asarray(shares, float)
        if len(source) != len(dataset):
            raise ValueError(f"{len(source)} source labels for {len(dataset)} items")
        if shares.ndim != 1 or len(shares) <= source.max(initial=-1) or np.any(shares < 0) or shares.sum() <= 0:
            raise ValueError(f"shares {shares.tolist()} must be one non-negative number per set, not all zero")
        self.dataset, self.seed = dataset, seed
        self.members = [np.nonzero(source == f)[0] for f in range(len(shares))]
        for f, m in enumerate(self.members):
            if shares[f] > 0 and len(m) == 0:
                raise ValueError(f"set {f} has a share of the epoch but no windows")
        length = int(length) or len(dataset)
        want = np.floor(shares / shares.sum() * length).astype(int)
        want[np.argmax(shares)] += length - want.sum()
        self.want = want
        self.set_epoch(0)

    def __getattr__(self, name):                    # skeleton, past, ... of the wrapped set
        if name == "dataset":
            raise AttributeError(name)
        return getattr(self.dataset, name)

    def set_epoch(self, epoch: int) -> None:
        rng = np.random.default_rng([self.seed, int(epoch), 7])
        picks = []
        for members, n in zip(self.members, self.want):
            rounds = -(-n // len(members)) if n else 0
            order = np.concatenate([rng.permutation(members) for _ in range(rounds)]) if rounds else members[:0]
            picks.append(order[:n])
        self.index = np.concatenate(picks)
        if hasattr(self.dataset, "set_epoch"):
            self.dataset.set_epoch(epoch)

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, k: int):
        return self.dataset[int(self.index[k])]
