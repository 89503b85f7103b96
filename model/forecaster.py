"""The two-stage forecaster: numpy in, numpy out (paper §3; docs/method.md §1).

Past joints [P, J, 3] and scene points [N, 3] in world space (metres, Z up) go in; future joints
[T, J, 3], contact maps [T, J, N] and contact points [T, J, 4] in world space come out. Everything
is computed relative to the root at the last observed frame, as the networks were trained. The
forecast keeps the character's own bone lengths (the median over the past frames) and the network's
bone directions (`keep_lengths`): a real skeleton's proportions are not the ones trained on. The
motion checkpoint may carry a pose gain (`pose_gain` in its metadata, set by `python -m model.calibrate`
on the validation splits): the forecast's root-relative pose moves that share of the way from the last
observed pose to the network's, a shrinkage that trades a network sure of another person's style for
the safer hold.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from .checkpoint import (
    DEFAULT_CONTACT_WEIGHTS,
    DEFAULT_MOTION_WEIGHTS,
    CheckpointError,
    CheckpointMeta,
    load_state,
    read_checkpoint,
)
from .contact import contact_maps, contact_points
from .contact_net import ContactNet, ContactNetConfig
from .motion_net import MotionNet, MotionNetConfig
from .skeleton import Skeleton, bone_lengths, from_model_pose, get_skeleton, to_model_pose, with_bone_lengths


@dataclass
class Forecast:
    """One forecast, world space. Batched forms carry a leading [B] on every array."""
    joints: np.ndarray           # [T, J, 3] metres
    contact_maps: np.ndarray     # [T, J, N] contact values in [0, 1]-ish (stage 1 is unbounded)
    contact_points: np.ndarray   # [T, J, 4] [x, y, z, flag]; zeros where not in contact
    timings: dict = field(default_factory=dict)    # seconds per step
    warnings: list = field(default_factory=list)   # sentences for the user


def with_pose_gain(joints: np.ndarray, last: np.ndarray, gain: float, root: int) -> np.ndarray:
    """joints [B, T, J, 3] with each frame's root-relative pose moved from the last observed one
    (last [B, J, 3]) by `gain` of the way to its own; the root path as it is."""
    held = last - last[:, root:root + 1]
    local = joints - joints[:, :, root:root + 1]
    return (joints[:, :, root:root + 1] + held[:, None] + gain * (local - held[:, None])).astype(joints.dtype)


def finish_forecast(joints: np.ndarray, past_joints: np.ndarray, skeleton: Skeleton, gain: float = 1.0,
                    keep_lengths: bool = True) -> np.ndarray:
    """The network's joints [B, T, J, 3] as the forecaster gives them: the pose gain from the last of
    past_joints [B, P, J, 3] (`with_pose_gain`), then the past's median bone lengths."""
    if gain != 1.0:
        joints = with_pose_gain(joints, past_joints[:, -1], gain, skeleton.root)
    if keep_lengths:
        lengths = np.median(bone_lengths(past_joints, skeleton), axis=1)          # [B, J-1]
        joints = with_bone_lengths(joints, lengths[:, None], skeleton).astype(np.float32)
    return joints


def pick_device(device: str = "auto") -> torch.device:
    """'auto' takes CUDA, then Apple MPS, then the CPU."""
    if device == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda")
        if getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available():
            return torch.device("mps")
        return torch.device("cpu")
    if device not in ("cpu", "cuda", "mps"):
        raise ValueError(f"unknown device {device!r}; use auto, cpu, cuda or mps")
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' was asked for, but this PyTorch build sees no CUDA GPU")
    if device == "mps" and not (getattr(torch.backends, "mps", None) and torch.backends.mps.is_available()):
        raise ValueError("device 'mps' was asked for, but Apple MPS is not available here")
    return torch.device(device)


def build_network(meta: CheckpointMeta) -> torch.nn.Module:
    """The network a checkpoint's metadata describes (weights not loaded)."""
    if meta.stage == "contact":
        return ContactNet(ContactNetConfig.from_dict(meta.config))
    if meta.stage == "motion":
        return MotionNet(MotionNetConfig.from_dict(meta.config))
    raise ValueError(f"unknown stage {meta.stage!r}")


def load_network(path, stage: str, skeleton: str | None = None) -> tuple[torch.nn.Module, CheckpointMeta]:
    """Read a checkpoint of the given stage, check its skeleton, and return the network in eval mode."""
    tensors, meta = read_checkpoint(path)
    if meta.stage != stage:
        raise CheckpointError(f"checkpoint {path}: holds the {meta.stage} network, "
                              f"but the {stage} network was expected here")
    if skeleton is not None and meta.skeleton != skeleton:
        raise CheckpointError(f"checkpoint {path}: was trained for the {meta.skeleton} skeleton, "
                              f"not {skeleton}")
    try:
        net = build_network(meta)
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"checkpoint {path}: its config cannot build a network ({e})") from None
    load_state(net, tensors, path)
    return net.eval(), meta


class Forecaster:
    """Stage 1 (contact maps) then stage 2 (motion).

    contact_net may be None when the motion network was trained without contacts (the ablation).
    keep_lengths: rebuild the forecast with the past's bone lengths (False: the network's own joints).
    pose_gain: None takes the motion checkpoint's (1.0 when it has none).
    """

    def __init__(self, contact_net: ContactNet | None, motion_net: MotionNet,
                 meta: CheckpointMeta, device: str = "auto", seed: int = 0, keep_lengths: bool = True,
                 pose_gain: float | None = None):
        self.meta = meta
        self.keep_lengths = keep_lengths
        self.pose_gain = float(meta.extra.get("pose_gain", 1.0) if pose_gain is None else pose_gain)
        self.skeleton: Skeleton = get_skeleton(meta.skeleton)
        self.device = pick_device(device)
        self.seed = seed
        self.contact_net = contact_net.to(self.device).eval() if contact_net is not None else None
        self.motion_net = motion_net.to(self.device).eval()
        if motion_net.config.use_contact and contact_net is None:
            raise ValueError("the motion network needs contacts, but no contact network was given")
        self.eps = meta.contact.eps
        self.files: dict = {}       # stage -> the checkpoint it came from (from_files), for messages

    @classmethod
    def from_files(cls, contact_path=None, motion_path=None, device: str = "auto",
                   seed: int = 0, skeleton: str | None = None, keep_lengths: bool = True,
                   pose_gain: float | None = None) -> "Forecaster":
        """Load both stages; None takes the weights shipped in model/weights/."""
        motion_path = Path(motion_path or DEFAULT_MOTION_WEIGHTS)
        if not motion_path.exists():
            raise CheckpointError(f"checkpoint {motion_path}: no such file. The shipped weights "
                                  "are made by `make train`; or choose weights files yourself")
        motion, meta = load_network(motion_path, "motion", skeleton)
        contact = None
        if motion.config.use_contact or contact_path is not None:
            contact_path = Path(contact_path or DEFAULT_CONTACT_WEIGHTS)
            contact, cmeta = load_network(contact_path, "contact", meta.skeleton)
            for key in ("past", "future", "fps", "sigma"):
                if getattr(cmeta, key) != getattr(meta, key):
                    raise CheckpointError(
                        f"checkpoint {contact_path}: {key} = {getattr(cmeta, key)} does not match "
                        f"{motion_path} ({getattr(meta, key)}); use two checkpoints of one training run")
        out = cls(contact, motion, meta, device=device, seed=seed, keep_lengths=keep_lengths, pose_gain=pose_gain)
        out.files = {"motion": motion_path, "contact": contact_path}
        return out

    def _require_finite(self, values: torch.Tensor, stage: str) -> None:
        """Broken weights give NaN: refuse them rather than key NaN contacts or bones."""
        if not bool(torch.isfinite(values).all()):
            where = self.files.get(stage)
            raise ValueError(f"the {stage} network{f' ({where})' if where else ''} gave NaN or infinite values: "
                             f"its weights are broken; choose other weights")

    # -- the forecast ---------------------------------------------------------------------------

    def forecast(self, past_joints: np.ndarray, scene_points: np.ndarray,
                 future_contacts: np.ndarray | None = None) -> Forecast:
        """past_joints [P, J, 3], scene_points [N, 3] (world, metres). future_contacts [T, J, 4]
        replaces stage 1's contact points (ground-truth contacts, for evaluation)."""
        fc = None if future_contacts is None else np.asarray(future_contacts)[None]
        out = self.forecast_batch(np.asarray(past_joints)[None], np.asarray(scene_points)[None], fc)
        return Forecast(out.joints[0], out.contact_maps[0], out.contact_points[0],
                        out.timings, out.warnings)

    @torch.inference_mode()
    def forecast_batch(self, past_joints: np.ndarray, scene_points: np.ndarray,
                       future_contacts: np.ndarray | None = None) -> Forecast:
        """past_joints [B, P, J, 3], scene_points [B, N, 3] → Forecast with [B, ...] arrays."""
        meta, sk = self.meta, self.skeleton
        # float64 until the last observed root is subtracted: 10 km from the origin float32 spacing is 1 mm
        past_joints = np.asarray(past_joints, dtype=np.float64)
        scene_points = np.asarray(scene_points, dtype=np.float64)
        sk.check(past_joints.shape, "past joints")
        if past_joints.ndim != 4 or past_joints.shape[1] != meta.past:
            raise ValueError(f"past joints have shape {past_joints.shape}; expected "
                             f"[B, {meta.past}, {sk.num_joints}, 3] ({meta.past} frames at {meta.fps:g} fps)")
        if scene_points.ndim != 3 or scene_points.shape[-1] != 3 or scene_points.shape[0] != past_joints.shape[0]:
            raise ValueError(f"scene points have shape {scene_points.shape}; expected [B, N, 3]")
        if not np.isfinite(past_joints).all():
            raise ValueError("past joints contain NaN or infinite values")
        if not np.isfinite(scene_points).all():
            raise ValueError("scene points contain NaN or infinite values")
        timings, warnings = {}, []
        dev = self.device
        b, n = past_joints.shape[0], scene_points.shape[1]
        origin = past_joints[:, -1, sk.root].copy()                       # [B, 3] float64
        past = torch.from_numpy((past_joints - origin[:, None, None]).astype(np.float32)).to(dev)
        pose = to_model_pose(past, sk.root)

        t0 = time.perf_counter()
        if future_contacts is not None:
            given = np.array(future_contacts, np.float64)
            given[..., :3] -= origin[:, None, None] * given[..., 3:]
            cont = torch.from_numpy(given.astype(np.float32)).to(dev)
            maps = torch.zeros(b, meta.future, sk.num_joints, n, device=dev)
        elif n == 0 or self.contact_net is None:
            if n == 0:
                warnings.append(f"no scene points within {meta.radius:g} m of the character: "
                                "forecast without contacts")
            cont = torch.zeros(b, meta.future, sk.num_joints, 4, device=dev)
            maps = torch.zeros(b, meta.future, sk.num_joints, n, device=dev)
        else:
            pts = torch.from_numpy((scene_points - origin[:, None]).astype(np.float32)).to(dev)
            net_pts = self._top_up(pts)
            past_maps = contact_maps(past, net_pts, meta.sigma)
            timings["contact_maps"] = time.perf_counter() - t0
            t1 = time.perf_counter()
            torch.manual_seed(self.seed)
            fut = self.contact_net(pose, net_pts, past_maps, future_only=True)[..., :n]  # [B, T, J, N]
            self._require_finite(fut, "contact")
            cont = contact_points(fut, pts, self.eps)
            maps = fut
            timings["contact_net"] = time.perf_counter() - t1
        t2 = time.perf_counter()
        y, _ = self.motion_net(pose, cont if self.motion_net.config.use_contact else None)
        self._require_finite(y, "motion")
        joints = from_model_pose(y, sk.root)                              # [B, T, J, 3]
        timings["motion_net"] = time.perf_counter() - t2
        cont_world = cont.double().cpu().numpy()
        cont_world[..., :3] += origin[:, None, None] * cont_world[..., 3:]
        local = joints.cpu().numpy().astype(np.float64)
        joints = finish_forecast(local, past_joints - origin[:, None, None], sk, self.pose_gain,
                                 self.keep_lengths) + origin[:, None, None]
        return Forecast(
            joints=joints,
            contact_maps=maps.float().cpu().numpy(),
            contact_points=cont_world,
            timings=timings, warnings=warnings)

    def _top_up(self, pts: torch.Tensor) -> torch.Tensor:
        """Repeat random points (seeded) up to the trained N when fewer were given, as in training."""
        b, n, _ = pts.shape
        want = self.meta.num_points
        if n >= want:
            return pts
        g = np.random.default_rng(self.seed)
        extra = torch.from_numpy(g.integers(0, n, size=(b, want - n))).to(pts.device)
        bi = torch.arange(b, device=pts.device)[:, None]
        return torch.cat([pts, pts[bi, extra]], dim=1)
