"""Stage 1, the contact network of `model.contact_net`, in numpy (paper §3.2, eq. 3-6)."""
from __future__ import annotations

import numpy as np

from ..checkpoint import CheckpointError
from ..configs import ContactNetConfig
from ..dct import dct_matrix, idct_matrix, padded_dct
from .geometry import Geometry
from .layers import GRU, Weights, as32, facing_turn, linear, turn_points
from .pvcnn import MAX_RESOLUTION, FeaturePropagation, SetAbstraction


def numpy_problem(config: ContactNetConfig) -> str:
    """Why the numpy engine does not run this config ("" when it does): voxel grids finer than
    MAX_RESOLUTION (the `paper` config's 32^3 grids)."""
    specs = [block[0] for block in config.sa_blocks] + [block[1] for block in config.fp_blocks]
    finest = max((spec[2] for spec in specs if spec), default=0)
    if finest > MAX_RESOLUTION:
        return (f"its voxel grids of {finest}^3 are finer than the numpy engine runs (at most {MAX_RESOLUTION}^3, "
                "as the `lite` networks): the `paper` networks run on PyTorch only (backend \"torch\")")
    return ""


class ContactNet:
    """PVCNN++ with a DCT-residual head: past poses + scene + past contact maps -> contact maps.

    Built from a checkpoint's arrays (`model.checkpoint.read_arrays`); `state` keeps them as read.
    """

    def __init__(self, config: ContactNetConfig, arrays: dict, path="<arrays>"):
        problem = numpy_problem(config)
        if problem:
            raise CheckpointError(f"checkpoint {path}: {problem}")
        self.config = c = config
        self.state = arrays
        w = arrays if isinstance(arrays, Weights) else Weights(arrays, path)
        frames = c.past + c.future
        self.dct_past = padded_dct(dct_matrix(frames)[:c.dct_n], c.past).astype(np.float32)   # [L, P]
        self.idct_l = idct_matrix(frames)[:, :c.dct_n].astype(np.float32)     # [P+T, L]
        coeffs = c.dct_n * c.num_joints
        self.x_enc = linear(w, "x_enc", c.num_joints * 3, c.nh_rnn)
        self.x_gru = GRU(w, "x_gru", c.nh_rnn, c.nh_rnn)
        self.sa, skip_channels, channels = [], [], 3 + coeffs
        for i, spec in enumerate(c.sa_blocks):
            skip_channels.append(channels)
            self.sa.append(SetAbstraction(w, f"sa.{i}", channels, spec))
            channels = self.sa[-1].out_channels
        skip_channels[0] = coeffs
        self.fp = []
        channels += c.nh_rnn
        for i, (spec, skip) in enumerate(zip(c.fp_blocks, reversed(skip_channels))):
            self.fp.append(FeaturePropagation(w, f"fp.{i}", channels, skip, spec))
            channels = self.fp[-1].out_channels
        # the head runs channel-first: weights [out, in], biases [out, 1]
        self.head1, self.head2 = ((as32(wt.T), bt[:, None]) for wt, bt in (
            linear(w, "out_mlp.0", channels, c.head_hidden), linear(w, "out_mlp.2", c.head_hidden, coeffs)))
        w.done()

    def pose_code(self, pose: np.ndarray) -> np.ndarray:
        """pose [B, P, J*3] -> GRU code [B, nh_rnn]."""
        weight, bias = self.x_enc
        return self.x_gru.last_state(pose @ weight + bias)

    def __call__(self, pose: np.ndarray, points: np.ndarray, past_maps: np.ndarray,
                 future_only: bool = False) -> np.ndarray:
        """pose [B, P, J*3] (`skeleton.to_model_pose`), points [B, N, 3], past_maps [B, P, J, N]
        -> contact maps [B, P+T, J, N] ([B, T, J, N] with future_only), as `model.contact_net.ContactNet`."""
        b, p, j, n = past_maps.shape
        maps = np.asarray(past_maps, np.float32).reshape(b, p, j * n)
        coeffs = np.stack([(self.dct_past @ maps[i]).reshape(-1, n) for i in range(b)])   # eq. 3-5
        return self.from_coefficients(pose, points, coeffs, future_only)

    def from_coefficients(self, pose: np.ndarray, points: np.ndarray, coeffs: np.ndarray,
                          future_only: bool = False, keep: int | None = None) -> np.ndarray:
        """As __call__ from the DCT coefficients of the padded past maps [B, L*J, N] (channel l*J + j:
        `contact.past_coefficients`, which never stores the maps); keep: the maps of the first points only."""
        c = self.config
        pose, points = np.asarray(pose, np.float32), np.asarray(points, np.float32)
        if c.canonical:                          # the maps, and so their coefficients, do not change
            turn = facing_turn(pose, c.hips)
            pose, points = turn_points(pose, turn), turn_points(points, turn)
        b, _, n = coeffs.shape
        codes = self.pose_code(pose)
        idct = self.idct_l[c.past:] if future_only else self.idct_l
        out = np.empty((b, len(idct), c.num_joints, n if keep is None else keep), np.float32)
        for i in range(b):
            self.one(Geometry(self, points[i]), coeffs[i], codes[i], idct, out[i])
        return out

    def one(self, geometry: Geometry, coeffs: np.ndarray, code: np.ndarray, idct: np.ndarray,
            out: np.ndarray) -> None:
        """One sample: the geometry of its points [N, 3], coefficients [L*J, N], pose code [nh], idct rows
        [F, L] -> the maps of the first out.shape[-1] points into out [F, J, n]."""
        points = geometry.levels[0]
        features, coords = (points, coeffs.T), points
        skips = []
        for i, sa in enumerate(self.sa):
            skips.append(features)
            features, coords = sa(features, coords, geometry, i)
        skips[0] = coeffs.T
        features = np.concatenate([features, np.broadcast_to(code, (features.shape[0], code.shape[0]))], axis=1)
        for j, (fp, skip) in enumerate(zip(self.fp, reversed(skips))):
            features = fp(features, skip, geometry, len(self.sa) - 1 - j)
        # The head channel-first ([C, n]): the residual lands in the coefficients' own layout (eq. 6), and the
        # inverse DCT writes the maps in place. (Blocks of 256 points, to keep the residual in the cache, were
        # slower: 1.16x at N = 2048, 1.28x at N = 5000.)
        (w1, b1), (w2, b2) = self.head1, self.head2
        n = out.shape[-1]
        hidden = np.tanh(w1 @ features[:n].T + b1)
        res = w2 @ hidden
        res += b2
        res += coeffs[:, :n]
        np.matmul(idct, res.reshape(self.config.dct_n, -1), out=out.reshape(len(idct), -1))
