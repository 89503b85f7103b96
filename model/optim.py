"""The optimiser both stages train with.

The authors use Adam with coupled L2 weight decay 1e-3 on *summed* losses (docs/method.md §8): next
to a gradient summed over ~10^7 map entries, a 1e-3·w term is negligible, so in effect there is no
regularisation. Our losses are means (paper eq. 7, 10-13), whose gradients are ~10^7 times smaller:
the same coupled 1e-3 would then dominate the gradient and, through Adam's normalisation, pull the
weights towards zero as hard as the data pulls them anywhere. We use AdamW's *decoupled* decay
instead, which shrinks weights by lr·wd per step whatever the loss scale, with wd = 1e-4: a light
regulariser (about 1 % shrinkage over 10^4 steps at lr 1e-3) that the mean-vs-sum choice cannot
change. Biases and normalisation parameters are not decayed.
"""
from __future__ import annotations

import torch

# The paper's learning rates (paper §4.1): contact network 5e-4, motion network 1e-3.
LEARNING_RATES = {"contact": 5e-4, "motion": 1e-3}
WEIGHT_DECAY = 1e-4


def make_optimizer(model: torch.nn.Module, stage: str, lr: float | None = None,
                   weight_decay: float = WEIGHT_DECAY) -> torch.optim.AdamW:
    decay, no_decay = [], []
    for name, p in model.named_parameters():
        if p.requires_grad:
            (decay if p.ndim > 1 else no_decay).append(p)
    groups = [{"params": decay, "weight_decay": weight_decay},
              {"params": no_decay, "weight_decay": 0.0}]
    return torch.optim.AdamW(groups, lr=lr if lr is not None else LEARNING_RATES[stage])


def linear_decay(optimizer: torch.optim.Optimizer, total_steps: int, fixed: int = 0):
    """Constant for `fixed` steps, then linear towards zero at `total_steps` (the authors' LambdaLR,
    stepped per optimiser step rather than per epoch, so short runs of a few epochs decay smoothly)."""
    def factor(step: int) -> float:
        return 1.0 - max(0, step - fixed) / float(total_steps - fixed + 1)
    return torch.optim.lr_scheduler.LambdaLR(optimizer, factor)

