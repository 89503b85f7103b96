"""Stage 2: the motion network (paper §3.3, eq. 8-13; docs/method.md §6).

A GRU encodes the past poses; a DCT-residual MLP predicts the root path from the DCT of the padded
past root, the past code and a GRU code of the future contact points; a per-frame decoder predicts
the root-relative pose from the previous pose, the root at that frame and that frame's contacts.
"""
from __future__ import annotations

import torch
import torch.nn as nn

from .configs import MotionNetConfig  # noqa: F401  (torch-free; imported from here as before)
from .dct import dct_matrix, dct_of_padded, idct_matrix
from .layers import facing_turn, init_small, turn_points


def _mlp_layer(n_in: int, n_out: int, bn: bool) -> list[nn.Module]:
    return [nn.Linear(n_in, n_out)] + ([nn.BatchNorm1d(n_out)] if bn else []) + [nn.Tanh()]


class MotionNet(nn.Module):
    def __init__(self, cfg: MotionNetConfig):
        super().__init__()
        self.config = cfg
        j3, nh, nm = cfg.num_joints * 3, cfg.nh_rnn, cfg.nh_mlp
        cont_dim = cfg.num_joints * 4 if cfg.use_contact else 0
        self.x_enc = nn.Linear(j3, nh)
        self.x_gru = nn.GRU(nh, nh)
        if cfg.use_contact:
            self.cont_enc = nn.Linear(cont_dim, nh)
            self.cont_gru = nn.GRU(nh, nh)
        root_in = cfg.dct_n * 3 + nh + (nh if cfg.use_contact else 0)
        bn = cfg.root_net_bn
        self.g_w1 = nn.Sequential(*_mlp_layer(root_in, nm, bn))
        self.g_w2 = nn.Sequential(*_mlp_layer(nm, nm, bn), *_mlp_layer(nm, nm, bn))
        self.g_w3 = nn.Sequential(*_mlp_layer(nm, nm, bn), *_mlp_layer(nm, nm, bn))
        self.g_w4 = nn.Linear(nm, cfg.dct_n * 3)
        self.out_enc = nn.Linear(j3 + 3 + cont_dim, nh)
        self.out_gru = nn.GRUCell(nh, nh)
        self.out_mlp = nn.Linear(nh, j3)
        # Both residual outputs start near zero, so an untrained net predicts the padded past root
        # (the path standing still) and holds the last pose: training starts at zero velocity.
        init_small(self.g_w4)
        init_small(self.out_mlp)
        n = cfg.past + cfg.future
        self.register_buffer("dct_m", torch.tensor(dct_matrix(n)[:cfg.dct_n], dtype=torch.float32),
                             persistent=False)
        self.register_buffer("idct_m", torch.tensor(idct_matrix(n)[:, :cfg.dct_n],
                                                    dtype=torch.float32), persistent=False)

    def forward(self, pose: torch.Tensor, contacts: torch.Tensor | None = None):
        """pose: [B, P, J*3] (`skeleton.to_model_pose`: root slot global, others root-relative);
        contacts: [B, T, J, 4] future contact points [q_x, q_y, q_z, flag] in the same frame as
        the root, zeros where not in contact (ignored when cfg.use_contact is False).

        Returns (y [B, T, J*3] future poses in the same representation, with the root slot equal
        to the root path; root_path [B, P+T, 3], past frames included).
        """
        if not self.config.canonical:
            return self._forecast(pose, contacts)
        turn = facing_turn(pose, self.config.hips)                       # [B, 3, 3]
        if contacts is not None and self.config.use_contact:
            contacts = torch.cat([turn_points(contacts[..., :3], turn), contacts[..., 3:]], dim=-1)
        y, root_path = self._forecast(turn_points(pose, turn), contacts)
        back = turn.transpose(1, 2)
        return turn_points(y, back), turn_points(root_path, back)

    def _forecast(self, pose: torch.Tensor, contacts: torch.Tensor | None):
        cfg = self.config
        b = pose.shape[0]
        r = slice(3 * cfg.root, 3 * cfg.root + 3)
        _, hx = self.x_gru(self.x_enc(pose).transpose(0, 1))
        hx = hx[0]                                                        # [B, nh]

        root_dct = dct_of_padded(self.dct_m, pose[:, :, r]).reshape(b, -1)   # [B, L*3], index 3l+c
        feats = [root_dct, hx]
        if cfg.use_contact:
            if contacts is None:
                raise ValueError("this motion network was built with contacts; pass contacts [B, T, J, 4]")
            cont = contacts.reshape(b, cfg.future, -1)
            _, hc = self.cont_gru(self.cont_enc(cont).transpose(0, 1))
            feats.append(hc[0])
        h = self.g_w1(torch.cat(feats, dim=1))
        h = self.g_w2(h) + h
        h = self.g_w3(h) + h
        root_dct = self.g_w4(h) + root_dct                               # residual in DCT space (eq. 8)
        root_path = self.idct_m @ root_dct.reshape(b, cfg.dct_n, 3)      # [B, P+T, 3]

        y_prev = pose[:, -1]
        out = []
        for i in range(cfg.future):
            parts = [y_prev, root_path[:, cfg.past + i]]
            if cfg.use_contact:
                parts.append(cont[:, i])
            # The hidden state is always the past code (as the authors' decoder); the recurrence
            # runs through the previous pose.
            hi = self.out_gru(self.out_enc(torch.cat(parts, dim=1)), hx)
            y = y_prev + self.out_mlp(hi)
            # The root slot is not supervised: feed back the predicted root path instead of letting
            # it drift through unsupervised residuals (docs/method.md §8).
            y = torch.cat([y[:, :r.start], root_path[:, cfg.past + i], y[:, r.stop:]], dim=1)
            out.append(y)
            y_prev = y
        return torch.stack(out, dim=1), root_path


def motion_loss(y: torch.Tensor, root_path: torch.Tensor, target: torch.Tensor,
                contacts: torch.Tensor | None, cfg: MotionNetConfig,
                weights: tuple[float, float, float] = (1.0, 1.0, 0.1),
                distance: str = "square") -> dict[str, torch.Tensor]:
    """Paper eq. 10-13, as means.

    distance: "square" (the paper's squared L2 per joint) or "l2" (the L2 distance itself, what the
    path and pose errors measure: a large error on a few windows weighs less than with squares).

    y: [B, T, J*3] predicted future poses; root_path: [B, P+T, 3]; target: [B, P+T, J, 3] global
    joints in the same frame; contacts: [B, T, J, 4] ground-truth future contact points (None
    skips the contact prior). weights = (lambda_root, lambda_local, lambda_contact).
    Returns {"loss", "root", "local", "contact"}.
    """
    if distance not in ("square", "l2"):
        raise ValueError(f"distance must be 'square' or 'l2', not {distance!r}")
    j, root, p = cfg.num_joints, cfg.root, cfg.past
    others = [k for k in range(j) if k != root]

    def dist(a, b):
        d2 = (a - b).square().sum(-1)
        return d2 if distance == "square" else (d2 + 1e-8).sqrt()

    fut = target[:, p:]
    true_root = fut[:, :, root]                                           # [B, T, 3]
    # eq. 10: the future root path (the authors also score the 30 past frames).
    pred_root = root_path[:, p:]
    l_root = dist(pred_root, true_root).mean()
    # eq. 11: root-relative pose of the non-root joints.
    yl = y.reshape(*y.shape[:2], j, 3)
    true_local = fut - true_root[:, :, None]
    l_local = dist(yl[:, :, others], true_local[:, :, others]).mean()
    losses = {"root": l_root, "local": l_local}
    loss = weights[0] * l_root + weights[1] * l_local
    if contacts is not None:
        # eq. 12: flagged joints of the predicted global pose pulled onto their contact points.
        glob = yl + pred_root[:, :, None]
        glob = torch.cat([glob[:, :, :root], pred_root[:, :, None], glob[:, :, root + 1:]], dim=2)
        d2 = (glob - contacts[..., :3]).square().sum(-1)
        l_cont = (contacts[..., 3] * d2).mean()
        losses["contact"] = l_cont
        loss = loss + weights[2] * l_cont
    losses["loss"] = loss
    return losses


def start_as_ablation(net: MotionNet, ablation: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """A state dict for the contact network `net` that forecasts exactly what the w/o-contact network
    with the tensors `ablation` forecasts, whatever the contacts: every shared weight copied, the
    columns that read the contact code (root MLP) and the contacts (pose decoder) zero, the contact
    encoder as `net` has it. Training then opens the zero columns only as far as contacts pay."""
    if not net.config.use_contact:
        raise ValueError("start_as_ablation builds a network with contacts from one without")
    if "cont_enc.weight" in ablation:
        raise ValueError("these tensors are of a network with contacts, not of the w/o-contact ablation")
    state = {}
    for name, value in net.state_dict().items():
        if name.startswith(("cont_enc.", "cont_gru.")):
            state[name] = value.clone()
        elif name in ("g_w1.0.weight", "out_enc.weight"):
            old = ablation[name]
            state[name] = torch.cat([old, old.new_zeros(old.shape[0], value.shape[1] - old.shape[1])], dim=1)
        else:
            state[name] = ablation[name].clone()
    return state
