"""The sizes of the two networks: config dataclasses, serialised into every checkpoint.

Plain Python (no torch), so that the numpy engine (`model.engine`) and the torch networks build from the
same configs, and a checkpoint's header is understood without PyTorch.

Point-voxel block specs are plain tuples, as in the authors' yml (docs/method.md §5):
- conv spec `(C_conv, n_conv, R)`: n_conv PVConv blocks, each in -> C_conv at voxel resolution R;
  None (or an empty tuple) means no PVConv;
- SA spec `(conv spec, (M_centers, radius_m, K_neighbors, (mlp channels...)))`;
- FP spec `((mlp channels...), conv spec)`.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, Optional

ConvSpec = Optional[tuple[int, int, int]]
SASpec = tuple[ConvSpec, tuple[int, float, int, tuple[int, ...]]]
FPSpec = tuple[tuple[int, ...], ConvSpec]

# The authors' blocks (their stage-1 config; docs/method.md §5): 15.23M params.
PAPER_SA_BLOCKS: tuple[SASpec, ...] = (
    ((64, 2, 32), (1024, 0.1, 32, (64, 128))),
    ((128, 2, 16), (256, 0.2, 32, (128, 128))),
    ((128, 2, 8), (64, 0.4, 32, (128, 256))),
    (None, (16, 0.8, 32, (256, 256, 512))),
)
PAPER_FP_BLOCKS: tuple[FPSpec, ...] = (
    ((256, 256), (256, 1, 8)),
    ((256, 256), (256, 1, 8)),
    ((256, 128), (128, 2, 16)),
    ((128, 128, 64), (64, 1, 32)),
)

# CPU inference inside Blender (docs/method.md §9: the dense Conv3d layers dominate). Three levels,
# N -> 256 -> 64 -> 16 centres (FPS is sequential: 336 steps in all); voxel grids of 8, and 16
# only on the final 32-channel level, where the maps need the detail; no PVConv at 64 points,
# whose R=8 context SA2 already gives. 1.31M parameters; ~75 ms at N = 5000 on 2 CPU threads.
LITE_SA_BLOCKS: tuple[SASpec, ...] = (
    ((32, 1, 8), (256, 0.25, 32, (32, 64))),
    ((64, 1, 8), (64, 0.5, 32, (64, 128))),
    (None, (16, 1.0, 32, (128, 128, 256))),
)
LITE_FP_BLOCKS: tuple[FPSpec, ...] = (
    ((128, 64), None),
    ((64, 64), (64, 1, 8)),
    ((64, 32), (32, 1, 16)),
)


def _as_tuples(x: Any) -> Any:
    """Nested lists (as JSON gives them back) -> nested tuples; other values unchanged."""
    return tuple(_as_tuples(v) for v in x) if isinstance(x, (list, tuple)) else x


def _as_lists(x: Any) -> Any:
    return [_as_lists(v) for v in x] if isinstance(x, (list, tuple)) else x


@dataclass
class ContactNetConfig:
    """Sizes of the contact network; serialised into checkpoints with `to_dict`.

    The defaults are the `lite` network; `paper()` gives the authors' one.
    """
    num_joints: int = 22
    past: int = 30                       # P frames observed
    future: int = 60                     # T frames forecast
    dct_n: int = 20                      # L DCT coefficients kept, of the P+T-point DCT
    nh_rnn: int = 128                    # pose GRU width
    sa_blocks: tuple[SASpec, ...] = LITE_SA_BLOCKS
    fp_blocks: tuple[FPSpec, ...] = LITE_FP_BLOCKS
    head_hidden: int = 128
    # Read every window turned about +z so the last observed hips line up with +x (stage 2's
    # `canonical`); the maps do not change with the turn. False: the paper's world orientation.
    canonical: bool = False
    hips: tuple[int, int] = (1, 2)

    def __post_init__(self):
        self.sa_blocks = _as_tuples(self.sa_blocks)
        self.fp_blocks = _as_tuples(self.fp_blocks)
        self.hips = tuple(self.hips)
        if len(self.sa_blocks) != len(self.fp_blocks):
            raise ValueError(f"ContactNetConfig needs one FP block per SA block, got "
                             f"{len(self.sa_blocks)} SA and {len(self.fp_blocks)} FP blocks")
        if not 0 < self.dct_n <= self.past + self.future:
            raise ValueError(f"dct_n = {self.dct_n} must be in 1..P+T = {self.past + self.future}")

    @classmethod
    def paper(cls, num_joints: int = 22) -> "ContactNetConfig":
        return cls(num_joints=num_joints, sa_blocks=PAPER_SA_BLOCKS, fp_blocks=PAPER_FP_BLOCKS)

    @classmethod
    def lite(cls, num_joints: int = 22) -> "ContactNetConfig":
        return cls(num_joints=num_joints, sa_blocks=LITE_SA_BLOCKS, fp_blocks=LITE_FP_BLOCKS)

    @property
    def is_paper_sized(self) -> bool:
        """True for the authors' blocks: their R = 32 grids are left to PyTorch (`model.engine`)."""
        return self.sa_blocks == PAPER_SA_BLOCKS and self.fp_blocks == PAPER_FP_BLOCKS

    def to_dict(self) -> dict:
        """JSON-safe: tuples become lists."""
        return {k: _as_lists(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "ContactNetConfig":
        # Checkpoints written before ContactSpec also kept sigma here; the checkpoint's own
        # `sigma` (CheckpointMeta) is the one the forecaster reads, so this copy is dropped.
        d = {k: v for k, v in d.items() if k != "sigma"}
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown ContactNetConfig keys {unknown}; known: {sorted(known)}")
        return cls(**d)                  # __post_init__ turns the block lists back into tuples


@dataclass
class MotionNetConfig:
    num_joints: int = 22
    root: int = 0
    past: int = 30
    future: int = 60
    dct_n: int = 60            # DCT coefficients of the root path
    nh_rnn: int = 128
    nh_mlp: int = 128
    use_contact: bool = True   # False: the paper's "w/o contact" ablation
    root_net_bn: bool = True
    # Turn every window about +z so the last observed hips line up with +x before the networks
    # read it, and the forecast back after (False: the paper's world orientation). hips: (left, right).
    canonical: bool = False
    hips: tuple[int, int] = (1, 2)

    @classmethod
    def paper(cls, num_joints: int = 22, root: int = 0) -> "MotionNetConfig":
        return cls(num_joints=num_joints, root=root)

    @classmethod
    def lite(cls, num_joints: int = 22, root: int = 0) -> "MotionNetConfig":
        # Stage 2 is already cheap (~0.5M parameters, a few ms on a CPU): lite keeps the paper's sizes,
        # and reads every window turned to the character's facing (`canonical`).
        return cls(num_joints=num_joints, root=root, canonical=True)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "MotionNetConfig":
        return cls(**d)
