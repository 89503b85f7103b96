"""Stage 2, the motion network of `model.motion_net`, in numpy (paper §3.3, eq. 8-9); the w/o-contact
ablation too (`use_contact` False)."""
from __future__ import annotations

import numpy as np

from ..configs import MotionNetConfig
from ..dct import dct_matrix, idct_matrix, padded_dct
from .layers import GRU, Weights, as32, facing_turn, linear, turn_points


class MotionNet:
    """Past poses (+ future contact points) -> future poses and the root path.

    Built from a checkpoint's arrays (`model.checkpoint.read_arrays`); `state` keeps them as read.
    """

    def __init__(self, config: MotionNetConfig, arrays: dict, path="<arrays>"):
        self.config = c = config
        self.state = arrays
        w = arrays if isinstance(arrays, Weights) else Weights(arrays, path)
        j3, nh, nm = c.num_joints * 3, c.nh_rnn, c.nh_mlp
        cont_dim = c.num_joints * 4 if c.use_contact else 0
        self.x_enc = linear(w, "x_enc", j3, nh)
        self.x_gru = GRU(w, "x_gru", nh, nh)
        if c.use_contact:
            self.cont_enc = linear(w, "cont_enc", cont_dim, nh)
            self.cont_gru = GRU(w, "cont_gru", nh, nh)
        step = 3 if c.root_net_bn else 2              # Linear [BN] Tanh per layer of the root MLP

        def layers(name, n_in, count):
            out = []
            for k in range(count):
                bn = f"{name}.{k * step + 1}" if c.root_net_bn else None
                out.append(linear(w, f"{name}.{k * step}", n_in, nm, batch_norm=bn))
                n_in = nm
            return out
        self.g_w1 = layers("g_w1", c.dct_n * 3 + nh + (nh if c.use_contact else 0), 1)
        self.g_w2 = layers("g_w2", nm, 2)
        self.g_w3 = layers("g_w3", nm, 2)
        self.g_w4 = linear(w, "g_w4", nm, c.dct_n * 3)
        self.out_enc = linear(w, "out_enc", j3 + 3 + cont_dim, nh)
        self.out_gru = GRU(w, "out_gru", nh, nh, cell=True)
        self.out_mlp = linear(w, "out_mlp", nh, j3)
        w.done()
        # The previous pose's share of the decoder's input gates, one product (folded in float64).
        self.pose_gates = as32(self.out_enc[0][:j3].astype(np.float64) @ self.out_gru.w_ih.astype(np.float64))
        n = c.past + c.future
        self.dct_past = padded_dct(dct_matrix(n)[:c.dct_n], c.past).astype(np.float32)     # [L, P]
        self.idct_m = idct_matrix(n)[:, :c.dct_n].astype(np.float32)

    def __call__(self, pose: np.ndarray, contacts: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """pose [B, P, J*3] (`skeleton.to_model_pose`), contacts [B, T, J, 4] in the same frame (ignored
        without use_contact) -> (y [B, T, J*3], root_path [B, P+T, 3]), as `model.motion_net.MotionNet`."""
        pose = np.asarray(pose, np.float32)
        if not self.config.canonical:
            return self.forecast(pose, contacts)
        turn = facing_turn(pose, self.config.hips)
        if contacts is not None and self.config.use_contact:
            contacts = np.asarray(contacts, np.float32)
            contacts = np.concatenate([turn_points(contacts[..., :3], turn), contacts[..., 3:]], axis=-1)
        y, root_path = self.forecast(turn_points(pose, turn), contacts)
        back = turn.transpose(0, 2, 1)
        return turn_points(y, back), turn_points(root_path, back)

    def forecast(self, pose: np.ndarray, contacts: np.ndarray | None):
        c = self.config
        b = pose.shape[0]
        r = slice(3 * c.root, 3 * c.root + 3)
        hx = self.x_gru.last_state(pose @ self.x_enc[0] + self.x_enc[1])              # [B, nh]
        root_dct = (self.dct_past @ pose[:, :, r]).reshape(b, -1)                       # [B, L*3], index 3l+c
        feats = [root_dct, hx]
        if c.use_contact:
            if contacts is None:
                raise ValueError("this motion network was built with contacts; pass contacts [B, T, J, 4]")
            cont = np.asarray(contacts, np.float32).reshape(b, c.future, -1)
            feats.append(self.cont_gru.last_state(cont @ self.cont_enc[0] + self.cont_enc[1]))

        def mlp(x, layers):
            for weight, bias in layers:
                x = np.tanh(x @ weight + bias)
            return x
        h = mlp(np.concatenate(feats, axis=1), self.g_w1)
        h = mlp(h, self.g_w2) + h
        h = mlp(h, self.g_w3) + h
        root_dct = h @ self.g_w4[0] + self.g_w4[1] + root_dct                        # eq. 8
        root_path = self.idct_m @ root_dct.reshape(b, c.dct_n, 3)                       # [B, P+T, 3]

        # The decoder's input layer splits over [previous pose, root, contacts]: the last two are known
        # for every frame before the loop, and the hidden state is always the past code, so are its gates.
        enc_w, enc_b = self.out_enc
        j3 = c.num_joints * 3
        future_root = np.ascontiguousarray(root_path[:, c.past:])                      # [B, T, 3]
        known = future_root @ enc_w[j3:j3 + 3] + enc_b
        if c.use_contact:
            known += cont @ enc_w[j3 + 3:]
        gru = self.out_gru
        gates_in = known @ gru.w_ih + gru.b_ih                                          # [B, T, 3nh]
        gates_h = hx @ gru.w_hh + gru.b_hh
        out_w, out_b = self.out_mlp
        y = pose[:, -1]
        out = np.empty((b, c.future, j3), np.float32)
        for i in range(c.future):
            hi = gru.step(y @ self.pose_gates + gates_in[:, i], hx, gates_h)
            y = y + (hi @ out_w + out_b)
            y[:, r] = future_root[:, i]       # the root slot follows the root path (docs/method.md §8)
            out[:, i] = y
        return out, root_path
