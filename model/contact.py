"""Contact maps and contact points (paper eq. 1-2, §3.3; docs/method.md, "Contact maps").

c[t, j, n] = exp(-|x_tj - S_n|^2 / (2 sigma^2)). A joint is in contact at a frame when its largest
contact value exceeds eps; eps is given as a distance d (0.3 m -> exp(-d^2 / 2 sigma^2) = 0.3247).

The method's three contact constants live in `ContactSpec` and nowhere else. torch is imported by the
functions that compute, so that checkpoint headers (which record a ContactSpec) are read without it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch

# exp(-80) is still a normal float; below that, contact values are zero for every purpose, and
# exp of arguments that underflow into denormals is ~15x slower on CPU (docs/method.md §9).
_MIN_EXPONENT = -80.0


def contact_threshold(distance: float, sigma: float) -> float:
    """The contact value of a joint `distance` metres from a point: the flag threshold eps."""
    return math.exp(-0.5 * distance * distance / (sigma * sigma))


@dataclass(frozen=True)
class ContactSpec:
    """The contact constants of one trained model: fixed at training time, recorded in its
    checkpoints (`CheckpointMeta.sigma`, `.radius`, `.contact_distance`), read back from them at run time."""
    sigma: float = 0.2                # contact map width (m), eq. 1
    radius: float = 2.5               # the scene is cropped to this distance of the last observed root (m)
    contact_distance: float = 0.3     # a joint this close to a scene point is in contact (m)

    @property
    def eps(self) -> float:
        """The contact value a map must exceed for a contact flag (0.3247 for the defaults)."""
        return contact_threshold(self.contact_distance, self.sigma)


def contact_maps(joints: torch.Tensor, points: torch.Tensor, sigma: float,
                 chunk_frames: int = 16) -> torch.Tensor:
    """Gaussian contact maps.

    joints: [B, F, J, 3]; points: [B, N, 3] (same frame and units). Returns [B, F, J, N].
    Computed frame-chunk by frame-chunk so the temporary distance tensor stays small.
    """
    import torch

    b, f, j, _ = joints.shape
    out = joints.new_empty(b, f, j, points.shape[1])
    scale = -0.5 / (sigma * sigma)
    for s in range(0, f, chunk_frames):
        x = joints[:, s:s + chunk_frames].reshape(b, -1, 3)
        d2 = torch.cdist(x, points).square_()
        out[:, s:s + chunk_frames] = (d2.mul_(scale).clamp_(min=_MIN_EXPONENT).exp_()
                                      .reshape(b, -1, j, points.shape[1]))
    return out


def contact_points(maps: torch.Tensor, points: torch.Tensor, eps: float) -> torch.Tensor:
    """Contact points from contact maps: the argmax scene point per frame and joint.

    maps: [B, F, J, N]; points: [B, N, 3]. Returns [B, F, J, 4] = [q_x, q_y, q_z, flag], with
    q = 0 where the largest value does not exceed eps (docs/method.md §3).
    """
    import torch

    value, idx = maps.max(dim=-1)                                  # [B, F, J]
    b = torch.arange(maps.shape[0], device=maps.device)[:, None, None]
    q = points[b, idx]                                             # [B, F, J, 3]
    flag = (value > eps).to(points.dtype)
    return torch.cat([q * flag[..., None], flag[..., None]], dim=-1)


def nearest_contact_points(joints: torch.Tensor, points: torch.Tensor, distance: float,
                           chunk_frames: int = 16) -> torch.Tensor:
    """Ground-truth contact points: the nearest scene point, flagged within `distance` metres.

    joints: [B, F, J, 3]; points: [B, N, 3]. Returns [B, F, J, 4]; the same as `contact_points`
    on exact maps with eps = contact_threshold(distance, sigma), without building the maps.
    """
    import torch

    b, f, j, _ = joints.shape
    out = joints.new_empty(b, f, j, 4)
    bi = torch.arange(b, device=joints.device)[:, None]
    for s in range(0, f, chunk_frames):
        x = joints[:, s:s + chunk_frames].reshape(b, -1, 3)
        d, idx = torch.cdist(x, points).min(dim=-1)                # [B, f*J]
        flag = (d < distance).to(points.dtype)
        q = points[bi, idx] * flag[..., None]
        out[:, s:s + chunk_frames] = torch.cat([q, flag[..., None]], -1).reshape(b, -1, j, 4)
    return out
