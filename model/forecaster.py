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

The networks run on the numpy engine (`model.engine`, the default: nothing beyond numpy, no PyTorch
import) or on PyTorch (`model.torch_backend`, imported only then: CPU, CUDA, Apple MPS); `pick_backend`.
"""
from __future__ import annotations

import importlib.util
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import engine
from .checkpoint import (
    DEFAULT_CONTACT_WEIGHTS,
    DEFAULT_MOTION_WEIGHTS,
    CheckpointError,
    CheckpointMeta,
    read_arrays,
    read_meta,
)
from .configs import ContactNetConfig
from .ground import foot_indices, stand_on_scene
from .skeleton import (
    Skeleton,
    bone_lengths,
    from_model_pose,
    get_skeleton,
    mirror_contacts,
    mirror_joints,
    to_model_pose,
    with_bone_lengths,
)


@dataclass
class Forecast:
    """One forecast, world space. Batched forms carry a leading [B] on every array."""
    joints: np.ndarray           # [T, J, 3] metres
    contact_maps: np.ndarray     # [T, J, N] contact values in [0, 1]-ish (stage 1 is unbounded)
    contact_points: np.ndarray   # [T, J, 4] [x, y, z, flag]; zeros where not in contact
    timings: dict = field(default_factory=dict)    # seconds per step
    warnings: list = field(default_factory=list)   # sentences for the user


def with_pose_gain(joints: np.ndarray, last: np.ndarray, gain, root: int) -> np.ndarray:
    """joints [B, T, J, 3] with each frame's root-relative pose and root height moved from the last
    observed ones (last [B, J, 3]) by `gain` (one, or one per forecast [B]) of the way to its own (a pose
    held keeps its height: on the validation worlds a held pose under the network's falling root put
    feet through the floor); the root's path over the ground as it is."""
    gain = np.reshape(np.asarray(gain, np.float64), (-1, 1, 1, 1))
    held = last - last[:, root:root + 1]
    local = joints - joints[:, :, root:root + 1]
    base = np.array(joints[:, :, root:root + 1], np.float64)
    base[..., 2] = last[:, None, root:root + 1, 2] + gain[..., 0] * (base[..., 2] - last[:, None, root:root + 1, 2])
    return (base + held[:, None] + gain * (local - held[:, None])).astype(joints.dtype)


STILL_SPEED = 0.4     # m/s: below this speed over the last third of a second, the path is damped
POSE_SPEED = 0.6      # m/s: below this speed the pose goes speed / POSE_SPEED of the way to the network's


def past_speed(past_joints: np.ndarray, root: int, fps: float) -> np.ndarray:
    """The root's speed over the ground (m/s) over the last third of a second of past_joints [B, P, J, 3]: [B]."""
    span = max(1, min(past_joints.shape[1] - 1, round(fps / 3)))
    return np.linalg.norm(past_joints[:, -1, root, :2] - past_joints[:, -1 - span, root, :2], axis=-1) * fps / span


def with_still_path(joints: np.ndarray, past_joints: np.ndarray, root: int, fps: float,
                    still_speed: float) -> np.ndarray:
    """joints [B, T, J, 3] with the path over the ground moved only speed / still_speed of the way
    from the last observed root to the network's, where the past's root (past_joints [B, P, J, 3])
    moved slower than `still_speed` (m/s, horizontally) over its last third of a second.

    A network trained on walking people forecasts a person standing in place walking off; on both
    validation worlds (the CMU validation split and a synthetic world of other scenes) most people
    seen standing stay where they stand for the next two seconds (model/weights/MODEL_CARD.md)."""
    keep = np.clip(past_speed(past_joints, root, fps) / still_speed, 0.0, 1.0)          # [B]
    out = np.array(joints, copy=True)
    moved = joints[:, :, root:root + 1, :2] - past_joints[:, -1, None, None, root, :2]  # [B, T, 1, 2]
    out[..., :2] -= ((1.0 - keep)[:, None, None, None] * moved).astype(out.dtype)
    return out


def finish_forecast(joints: np.ndarray, past_joints: np.ndarray, skeleton: Skeleton, gain: float = 1.0,
                    keep_lengths: bool = True, still_speed: float = 0.0, fps: float = 30.0,
                    pose_speed: float = 0.0) -> np.ndarray:
    """The network's joints [B, T, J, 3] as the forecaster gives them: the pose gain from the last of
    past_joints [B, P, J, 3] (`with_pose_gain`: `gain`, or with pose_speed > 0 each forecast's
    min(1, speed / pose_speed), `past_speed`), the path of a body seen standing damped
    (`with_still_path`; still_speed 0: not), then the past's median bone lengths.

    The speed's gain: on both validation worlds the network's pose was worth little for a person seen
    standing (best held) and most of all for a person walking fast (model/weights/MODEL_CARD.md)."""
    if pose_speed > 0:
        gain = np.clip(past_speed(past_joints, skeleton.root, fps) / pose_speed, 0.0, 1.0)
    if np.any(np.asarray(gain) != 1.0):
        joints = with_pose_gain(joints, past_joints[:, -1], gain, skeleton.root)
    if still_speed > 0:
        joints = with_still_path(joints, past_joints, skeleton.root, fps, still_speed)
    if keep_lengths:
        lengths = np.median(bone_lengths(past_joints, skeleton), axis=1)          # [B, J-1]
        joints = with_bone_lengths(joints, lengths[:, None], skeleton).astype(np.float32)
    return joints


BACKENDS = ("auto", "numpy", "torch")


def pick_device(device: str = "auto"):
    """The torch.device a device name picks ('auto': CUDA, then Apple MPS, then the CPU); imports torch."""
    from .torch_backend import torch_device
    return torch_device(device)


def torch_importable() -> bool:
    """True when PyTorch can be imported here (checked without importing it)."""
    try:
        return importlib.util.find_spec("torch") is not None
    except (ImportError, ValueError):
        return False


def pick_backend(backend: str = "auto", device: str = "auto", contact_config: ContactNetConfig | None = None) -> str:
    """"numpy" or "torch" for a backend and device name.

    auto takes the numpy engine: it needs nothing beyond numpy, starts without importing PyTorch (2-3 s)
    and runs the `lite` networks on a CPU faster (`make bench-model`); PyTorch only where a GPU is named (cuda, mps)
    or the contact network is one the engine refuses (`engine.numpy_problem`: the `paper` one) and
    PyTorch is installed. A GPU is never probed for under auto (that would import torch): ask for it.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; use {', '.join(BACKENDS)}")
    if device not in ("auto", "cpu", "cuda", "mps"):
        raise ValueError(f"unknown device {device!r}; use auto, cpu, cuda or mps")
    gpu = device in ("cuda", "mps")
    if backend == "numpy" and gpu:
        raise ValueError(f"device {device!r} was asked for with the numpy backend, which runs on the CPU; "
                         "use backend 'torch' (or 'auto') for a GPU")
    if backend == "auto":
        refused = contact_config is not None and engine.numpy_problem(contact_config)
        backend = "torch" if gpu or (refused and torch_importable()) else "numpy"
    if backend == "torch" and not torch_importable():
        raise ValueError(f"PyTorch was asked for ({'device ' + repr(device) if gpu else 'backend torch'}), but it "
                         "is not installed here; the numpy engine (backend 'numpy' or 'auto') needs nothing else")
    return backend


def read_network(path, stage: str, skeleton: str | None, backend: str):
    """Read a checkpoint of the given stage, check its skeleton, and build its network for the backend
    ("numpy": `model.engine`, "torch": an nn.Module in eval mode). Returns (network, metadata)."""
    arrays, meta = read_arrays(path)
    if meta.stage != stage:
        raise CheckpointError(f"checkpoint {path}: holds the {meta.stage} network, "
                              f"but the {stage} network was expected here")
    if skeleton is not None and meta.skeleton != skeleton:
        raise CheckpointError(f"checkpoint {path}: was trained for the {meta.skeleton} skeleton, "
                              f"not {skeleton}")
    if backend == "torch":
        from .torch_backend import torch_network
        return torch_network(meta, arrays, path), meta
    return engine.build_network(meta, arrays, path), meta


def load_network(path, stage: str, skeleton: str | None = None):
    """The torch network (eval mode) and metadata of a checkpoint: `read_network` on PyTorch."""
    return read_network(path, stage, skeleton, "torch")


def numpy_twin(net):
    """A numpy network (returned as it is) or a torch one rebuilt in the numpy engine from its state."""
    if net is None or isinstance(net, (engine.ContactNet, engine.MotionNet)):
        return net
    from .torch_backend import numpy_state
    build = engine.ContactNet if isinstance(net.config, ContactNetConfig) else engine.MotionNet
    return build(net.config, numpy_state(net), "<in memory>")


class Forecaster:
    """Stage 1 (contact maps) then stage 2 (motion).

    The networks may be numpy ones (`model.engine`) or torch ones; `backend` runs them on the numpy
    engine or on PyTorch ("auto": `pick_backend`), turning them into the other kind where needed.
    contact_net may be None when the motion network was trained without contacts (the ablation).
    device: auto, cpu, cuda or mps (a GPU means PyTorch). threads: CPU threads of the backend (PyTorch's
    intra-op threads, or numpy's BLAS threads: `engine.threads`); None leaves them as they are.
    keep_lengths: rebuild the forecast with the past's bone lengths (False: the network's own joints).
    pose_gain: None takes the motion checkpoint's (1.0 when it has none).
    stand: raise the forecast body where a foot would be below the scene points (`ground.stand_on_scene`).
    still_speed: damp the path of a body seen standing (`with_still_path`); None: STILL_SPEED, 0: off.
    pose_speed: the pose gain from the speed seen (`finish_forecast`); None: POSE_SPEED, 0: the
    checkpoint's one pose gain instead.
    mirror: the motion forecast is the mean of the network's forecast and its forecast of the mirrored
    body (left and right swapped, `skeleton.mirror_joints`, with its contact points), mirrored back.
    """

    def __init__(self, contact_net, motion_net, meta: CheckpointMeta, device: str = "auto", seed: int = 0,
                 keep_lengths: bool = True, pose_gain: float | None = None, backend: str = "auto",
                 threads: int | None = None, stand: bool = True, still_speed: float | None = None,
                 pose_speed: float | None = None, mirror: bool = True):
        self.meta = meta
        self.mirror = mirror
        self.keep_lengths, self.stand = keep_lengths, stand
        self.still_speed = STILL_SPEED if still_speed is None else float(still_speed)
        self.pose_speed = POSE_SPEED if pose_speed is None else float(pose_speed)
        self.pose_gain = float(meta.extra.get("pose_gain", 1.0) if pose_gain is None else pose_gain)
        self.skeleton: Skeleton = get_skeleton(meta.skeleton)
        self.feet = foot_indices(self.skeleton)
        self.seed = seed
        self.threads = threads
        if motion_net.config.use_contact and contact_net is None:
            raise ValueError("the motion network needs contacts, but no contact network was given")
        self.backend = pick_backend(backend, device, None if contact_net is None else contact_net.config)
        if self.backend == "torch":
            from .torch_backend import TorchRunner, torch_device
            self.runner = TorchRunner(contact_net, motion_net, torch_device(device), seed)
            self.device = self.runner.device.type
        else:
            self.runner = engine.NumpyRunner(numpy_twin(contact_net), numpy_twin(motion_net))
            self.device = "cpu"
        self.contact_net, self.motion_net = self.runner.contact_net, self.runner.motion_net
        self.eps = meta.contact.eps
        self.files: dict = {}       # stage -> the checkpoint it came from (from_files), for messages

    @classmethod
    def from_files(cls, contact_path=None, motion_path=None, device: str = "auto", seed: int = 0,
                   skeleton: str | None = None, keep_lengths: bool = True, pose_gain: float | None = None,
                   backend: str = "auto", threads: int | None = None, stand: bool = True,
                   still_speed: float | None = None, pose_speed: float | None = None,
                   mirror: bool = True) -> "Forecaster":
        """Load both stages; None takes the weights shipped in model/weights/."""
        motion_path = Path(motion_path or DEFAULT_MOTION_WEIGHTS)
        if not motion_path.exists():
            raise CheckpointError(f"checkpoint {motion_path}: no such file. The shipped weights "
                                  "are made by `make train`; or choose weights files yourself")
        meta = read_meta(motion_path)
        use_contact = bool(meta.config.get("use_contact", True))
        if use_contact or contact_path is not None:
            contact_path = Path(contact_path or DEFAULT_CONTACT_WEIGHTS)
            cmeta = read_meta(contact_path)
            try:
                config = ContactNetConfig.from_dict(cmeta.config)
            except (TypeError, ValueError) as e:
                raise CheckpointError(f"checkpoint {contact_path}: its config cannot build a network ({e})") from None
            backend = pick_backend(backend, device, config)
        else:
            backend = pick_backend(backend, device)
        motion, meta = read_network(motion_path, "motion", skeleton, backend)
        contact = None
        if contact_path is not None:
            contact, cmeta = read_network(contact_path, "contact", meta.skeleton, backend)
            for key in ("past", "future", "fps", "sigma"):
                if getattr(cmeta, key) != getattr(meta, key):
                    raise CheckpointError(
                        f"checkpoint {contact_path}: {key} = {getattr(cmeta, key)} does not match "
                        f"{motion_path} ({getattr(meta, key)}); use two checkpoints of one training run")
        out = cls(contact, motion, meta, device=device, seed=seed, keep_lengths=keep_lengths, pose_gain=pose_gain,
                  backend=backend, threads=threads, stand=stand, still_speed=still_speed, pose_speed=pose_speed,
                  mirror=mirror)
        out.files = {"motion": motion_path, "contact": contact_path}
        return out

    def _require_finite(self, values: np.ndarray, stage: str) -> None:
        """Broken weights give NaN: refuse them rather than key NaN contacts or bones (one sum: NaN or inf
        anywhere makes it so, and it allocates nothing)."""
        if not np.isfinite(values.sum()):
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
        if self.threads:
            self.use_threads(self.threads)
        timings, warnings = {}, []
        b, n = past_joints.shape[0], scene_points.shape[1]
        origin = past_joints[:, -1, sk.root].copy()                       # [B, 3] float64
        past64, points64 = past_joints - origin[:, None, None], scene_points - origin[:, None]
        past = past64.astype(np.float32)
        pose = to_model_pose(past, sk.root)
        empty_maps = np.zeros((b, meta.future, sk.num_joints, n), np.float32)
        if future_contacts is not None:
            given = np.array(future_contacts, np.float64)
            given[..., :3] -= origin[:, None, None] * given[..., 3:]
            cont, maps = given.astype(np.float32), empty_maps
        elif n == 0 or self.contact_net is None:
            if n == 0:
                warnings.append(f"no scene points within {meta.radius:g} m of the character: "
                                "forecast without contacts")
            cont, maps = np.zeros((b, meta.future, sk.num_joints, 4), np.float32), empty_maps
        else:
            pts = points64.astype(np.float32)
            maps, cont = self.runner.contacts(pose, past, pts, self._top_up(pts), meta.sigma, self.eps, timings)
            self._require_finite(maps, "contact")
        t2 = time.perf_counter()
        y = self.runner.motion(pose, cont)
        self._require_finite(y, "motion")
        local = from_model_pose(y, sk.root).astype(np.float64)            # [B, T, J, 3]
        if self.mirror:
            seen = self.runner.motion(to_model_pose(mirror_joints(past, sk), sk.root), mirror_contacts(cont, sk))
            self._require_finite(seen, "motion")
            local = 0.5 * (local + mirror_joints(from_model_pose(seen, sk.root).astype(np.float64), sk))
        timings["motion_net"] = time.perf_counter() - t2
        cont_world = cont.astype(np.float64)
        cont_world[..., :3] += origin[:, None, None] * cont_world[..., 3:]
        joints = finish_forecast(local, past64, sk, self.pose_gain,
                                 self.keep_lengths, self.still_speed, meta.fps, self.pose_speed)
        if self.stand and n and self.feet:
            floors = past64[:, -1, self.feet, 2].min(axis=1)                          # the feet last seen
            joints = stand_on_scene(joints, points64, self.feet, floors=floors)
        joints = joints + origin[:, None, None]
        return Forecast(joints=joints, contact_maps=maps, contact_points=cont_world,
                        timings=timings, warnings=warnings)

    def use_threads(self, threads: int) -> None:
        """Run the backend on `threads` CPU threads (process-wide: PyTorch's, or numpy's BLAS)."""
        if self.backend == "torch":
            import torch
            torch.set_num_threads(threads)
        else:
            engine.threads.set_blas_threads(threads)

    def _top_up(self, pts: np.ndarray) -> np.ndarray:
        """Repeat random points (seeded) up to the trained N when fewer were given, as in training."""
        b, n, _ = pts.shape
        want = self.meta.num_points
        if n >= want:
            return pts
        extra = np.random.default_rng(self.seed).integers(0, n, size=(b, want - n))
        return np.concatenate([pts, pts[np.arange(b)[:, None], extra]], axis=1)
