"""Stage 1: contact prediction (paper §3.2, eq. 3-7; docs/method.md §5).

The past contact maps are padded with their last frame and turned into L DCT coefficients per
joint and scene point. A PVCNN++ over [xyz, coefficients] per point, with a GRU code of the past
poses joined at its bottleneck, predicts a residual on those coefficients (eq. 6); the inverse
DCT gives the contact maps of all P+T frames, the past ones included.
"""
from __future__ import annotations

import torch
from torch import nn

# The config lives in a torch-free module (the numpy engine builds from it too); imported from here as before.
from .configs import (  # noqa: F401
    LITE_FP_BLOCKS,
    LITE_SA_BLOCKS,
    PAPER_FP_BLOCKS,
    PAPER_SA_BLOCKS,
    ContactNetConfig,
)
from .dct import dct_matrix, dct_of_padded, idct_matrix
from .layers import facing_turn, init_small, turn_points
from .pvcnn import FeaturePropagation, SetAbstraction


class ContactNet(nn.Module):
    """PVCNN++ with a DCT-residual head: past poses + scene + past contact maps -> all maps."""

    def __init__(self, config: ContactNetConfig):
        super().__init__()
        self.config = config
        c = config
        frames = c.past + c.future
        coeffs = c.dct_n * c.num_joints                               # L*J features per point
        self.register_buffer("dct_l", torch.from_numpy(dct_matrix(frames)[:c.dct_n]).float(),
                             persistent=False)                        # [L, P+T]
        self.register_buffer("idct_l", torch.from_numpy(idct_matrix(frames)[:, :c.dct_n]).float(),
                             persistent=False)                        # [P+T, L]

        self.x_enc = nn.Linear(c.num_joints * 3, c.nh_rnn)            # no activation (as authors)
        self.x_gru = nn.GRU(c.nh_rnn, c.nh_rnn, batch_first=True)

        self.sa = nn.ModuleList()
        skip_channels = []
        channels = 3 + coeffs                                         # [xyz, DCT] per point
        for spec in c.sa_blocks:
            skip_channels.append(channels)
            self.sa.append(SetAbstraction(channels, spec))
            channels = self.sa[-1].out_channels
        skip_channels[0] = coeffs                                     # first skip: DCT, no xyz

        self.fp = nn.ModuleList()
        channels += c.nh_rnn                                          # pose code at the bottleneck
        for spec, skip in zip(c.fp_blocks, reversed(skip_channels)):
            self.fp.append(FeaturePropagation(channels, skip, spec))
            channels = self.fp[-1].out_channels

        self.out_mlp = nn.Sequential(nn.Linear(channels, c.head_hidden), nn.Tanh(),
                                     nn.Linear(c.head_hidden, coeffs))
        # The residual head starts near zero: an untrained net repeats the last past map (eq. 4-6).
        init_small(self.out_mlp[-1])

    def _check_inputs(self, pose, points, past_maps):
        c = self.config
        b, n = points.shape[0], points.shape[1]
        expected = {"pose": (pose, (b, c.past, c.num_joints * 3)),
                    "points": (points, (b, n, 3)),
                    "past_maps": (past_maps, (b, c.past, c.num_joints, n))}
        for name, (t, shape) in expected.items():
            if tuple(t.shape) != shape:
                raise ValueError(f"ContactNet: {name} has shape {tuple(t.shape)}, expected "
                                 f"{list(shape)} (P={c.past}, J={c.num_joints}, N={n})")

    def pose_code(self, pose: torch.Tensor) -> torch.Tensor:
        """pose [B, P, J*3] (`skeleton.to_model_pose`) -> GRU code h_n [B, nh_rnn]."""
        _, h = self.x_gru(self.x_enc(pose))
        return h[0]

    def input_coefficients(self, past_maps: torch.Tensor) -> torch.Tensor:
        """past_maps [B, P, J, N] -> DCT of the padded maps [B, L*J, N], channel l*J + j (eq. 3-5)."""
        b, p, j, n = past_maps.shape
        h = dct_of_padded(self.dct_l, past_maps.reshape(b, p, j * n))   # [B, L, J*N]
        return h.reshape(b, self.config.dct_n * j, n)

    def forward(self, pose: torch.Tensor, points: torch.Tensor,
                past_maps: torch.Tensor, future_only: bool = False) -> torch.Tensor:
        """Contact maps of all P+T frames (training), or of the T future frames only (inference:
        decoding the past costs time and memory nobody reads).

        pose: [B, P, J*3] in the `skeleton.to_model_pose` representation (metres);
        points: [B, N, 3] scene points, same frame and units; past_maps: [B, P, J, N] (eq. 1-2).
        Returns [B, P+T, J, N] (or [B, T, J, N] with future_only), unbounded (no sigmoid, as the
        authors).
        """
        self._check_inputs(pose, points, past_maps)
        if self.config.canonical:
            turn = facing_turn(pose, self.config.hips)
            pose, points = turn_points(pose, turn), turn_points(points, turn)
        b, _, j, n = past_maps.shape
        coeffs = self.input_coefficients(past_maps)                   # [B, L*J, N]
        coords = points.transpose(1, 2)                               # [B, 3, N]

        features = torch.cat([coords, coeffs], dim=1)
        skips, skip_coords = [], []
        for sa in self.sa:
            skips.append(features)
            skip_coords.append(coords)
            features, coords = sa(features, coords)
        skips[0] = coeffs

        code = self.pose_code(pose)                                   # [B, nh]
        features = torch.cat([features, code[:, :, None].expand(-1, -1, features.shape[2])], 1)
        for fp, skip, fine in zip(self.fp, reversed(skips), reversed(skip_coords)):
            features = fp(features, coords, skip, fine)
            coords = fine

        residual = self.out_mlp(features.transpose(1, 2)).transpose(1, 2)  # [B, L*J, N]
        out = (coeffs + residual).reshape(b, self.config.dct_n, j * n)     # eq. 6
        idct = self.idct_l[self.config.past:] if future_only else self.idct_l
        return torch.matmul(idct, out).reshape(b, -1, j, n)


def contact_loss(pred: torch.Tensor, target: torch.Tensor, peak_weight: float = 0.0,
                 peak_at: str = "max") -> torch.Tensor:
    """Eq. 7: squared error, averaged over the (P+T)*J*N entries and the batch.

    pred, target: [B, P+T, J, N]. A mean, not the authors' sum (docs/method.md §8).
    peak_weight > 0 adds a squared error per joint and frame (averaged over B*(P+T)*J) on the value a
    contact flag is decided on: a mean over N points lets an uncertain future flatten the peak below
    the flag threshold at little cost, the peak term does not. peak_at "max": the predicted map's
    largest value against the true one's; "true": the predicted value at the true map's peak point
    against that peak (the contact point itself, not any point, must stand out).
    """
    loss = (pred - target).square().mean()
    if peak_weight:
        peak, where = target.max(-1)
        if peak_at == "max":
            got = pred.amax(-1)
        elif peak_at == "true":
            got = pred.gather(-1, where[..., None])[..., 0]
        else:
            raise ValueError(f"peak_at must be 'max' or 'true', not {peak_at!r}")
        loss = loss + peak_weight * (got - peak).square().mean()
    return loss
