"""Motion sequences on disk: our .npz format, and readers for the paper's datasets.

Every reader returns `MotionSequence`s: joints [F, J, 3] float32 (world, metres, Z up, 30 fps)
and the scene as points [M, 3] float32 in the same frame.

Our sequence files (.npz, written by `save_sequence`, e.g. by `python -m model.data.synthetic`)
    joints               [F, J, 3] float32   world joint positions, metres, Z up
    scene_points         [M, 3] float32      scene surface points, same frame
    skeleton             str                 "smplx22" or "gtaim21" (model/skeleton.py)
    fps                  float               30
    scene_id             str                 sequences sharing it share a scene (the split is by scene)
  optional, from the synthetic generator:
    contact_joint_point  [F, J] int32        index into scene_points of the point each joint touches, -1 none
    behaviour            [F] int8            index into behaviour_names
    behaviour_names      [B] str
    solid_boxes          [K, 6] float32      the scene's solids (xmin, ymin, zmin, xmax, ymax, zmax)
    solid_kinds          [K] int8            index into model.world.scenes.KIND_NAMES

GTA-IM, as processed by the reference code (docs/method.md §2): `<recording>_r<room:03d>_sf<k>.npz`
with `joints` [fn, 21, 3] float64 (the whole recording), `scene_points` [M, 3] (the 2 cm cloud of
chunk k), `scene_colors`, `room`. `load_sequence` reads one; `load_gtaim` reads a folder with the
paper's room split (train r001 r002 r003 r006, test r010 r011 r013), every file (not the
reference's one-file debug break), joints as float32, and pairs each chunk's scene with that
chunk's frames only (the reference pairs the whole recording with every chunk's cloud).

PROX (Hassan et al. 2019), for users who have the scans and SMPL-X fits: SMPL-X joints must be
exported as arrays first (the fits are per-frame body-model parameters; run the SMPL-X model on
them, e.g. with the `smplx` package, and keep the first 22 joints). `load_prox` expects
    <root>/scenes/<Scene>.ply          the PROX scan (its vertices are the points); or <Scene>.npy [M, 3]
    <root>/cam2world/<Scene>.json      4x4 camera-to-world matrix, as shipped with PROX
    <root>/joints/<Scene>_<subject>_<take>.npy   [F, >=22, 3] SMPL-X joints in the camera frame,
                                       30 fps (the first 22 are the body joints, in SMPL-X order)
      or .npz with `joints`, and optionally `frame` ("camera" (default) or "world") and `fps`
The scene name is the recording name up to its first underscore; the split is the paper's
(train: N3Library MPH112 MPH11 MPH8 BasementSittingBooth N0Sofa N3Office Werkraum; test: MPH16
MPH1Library N0SittingBooth N3OpenArea). PROX's world frame is Z up; pass up_axis="y" for data
exported Y up. Scans are voxel-averaged to 2 cm, the density of the other sources.
"""
from __future__ import annotations

import hashlib
import io
import json
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..skeleton import SMPLX22, get_skeleton

GTAIM_TRAIN_ROOMS = ("r001", "r002", "r003", "r006")
GTAIM_TEST_ROOMS = ("r010", "r011", "r013")
GTAIM_CHUNK = 1000            # frames per "sf" chunk in the reference preprocessing
PROX_TRAIN_SCENES = ("N3Library", "MPH112", "MPH11", "MPH8", "BasementSittingBooth", "N0Sofa",
                     "N3Office", "Werkraum")
PROX_TEST_SCENES = ("MPH16", "MPH1Library", "N0SittingBooth", "N3OpenArea")


@dataclass
class MotionSequence:
    joints: np.ndarray                      # [F, J, 3] float32, world metres, Z up
    scene_points: np.ndarray                # [M, 3] float32
    skeleton: str
    fps: float
    scene_id: str
    name: str = ""
    contact_joint_point: np.ndarray | None = None   # [F, J] int32, -1 where none
    behaviour: np.ndarray | None = None             # [F] int
    behaviour_names: tuple[str, ...] | None = None
    solid_boxes: np.ndarray | None = None           # [K, 6] float32
    solid_kinds: np.ndarray | None = None           # [K] int

    def __post_init__(self):
        self.joints = np.asarray(self.joints, np.float32)
        self.scene_points = np.asarray(self.scene_points, np.float32).reshape(-1, 3)
        get_skeleton(self.skeleton).check(self.joints.shape, f"sequence {self.name or self.scene_id!r}")
        if self.joints.ndim != 3:
            raise ValueError(f"sequence {self.name!r}: joints must be [frames, joints, 3], got "
                             f"{self.joints.shape}")
        if not np.isfinite(self.joints).all():
            raise ValueError(f"sequence {self.name!r} has NaN or infinite joint positions")
        if self.contact_joint_point is not None:
            self.contact_joint_point = np.asarray(self.contact_joint_point, np.int32)
            if self.contact_joint_point.shape != self.joints.shape[:2]:
                raise ValueError(f"sequence {self.name!r}: contact_joint_point has shape "
                                 f"{self.contact_joint_point.shape}, joints {self.joints.shape[:2]}")

    @property
    def frames(self) -> int:
        return len(self.joints)


def file_digest(path) -> str:
    """The SHA-256 of a file's bytes, hex (a data file against a split, the weights a cache was built with)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def windows_in(frames: int, window: int = 90, stride: int = 5) -> int:
    """How many `window`-frame windows, one every `stride` frames, a sequence of `frames` frames holds."""
    return max(0, (frames - window) // stride + 1)


def _npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asanyarray(a), allow_pickle=False)
    return buf.getvalue()


def save_sequence(path, seq: MotionSequence) -> None:
    """Write a sequence file. Byte-identical for identical sequences (fixed zip timestamps), so
    generated data sets can be compared by checksum."""
    arrays = {"joints": seq.joints.astype(np.float32), "scene_points": seq.scene_points.astype(np.float32),
              "skeleton": np.array(seq.skeleton), "fps": np.array(float(seq.fps)),
              "scene_id": np.array(seq.scene_id), "name": np.array(seq.name)}
    if seq.contact_joint_point is not None:
        arrays["contact_joint_point"] = seq.contact_joint_point.astype(np.int32)
    if seq.behaviour is not None:
        arrays["behaviour"] = np.asarray(seq.behaviour, np.int8)
        arrays["behaviour_names"] = np.array(seq.behaviour_names)
    if seq.solid_boxes is not None:
        arrays["solid_boxes"] = np.asarray(seq.solid_boxes, np.float32)
        arrays["solid_kinds"] = np.asarray(seq.solid_kinds, np.int8)
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".part")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for key, a in arrays.items():
            info = zipfile.ZipInfo(key + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, _npy_bytes(a))
    tmp.replace(path)


def _gtaim_chunk(path: Path, n_frames: int, chunk: int = GTAIM_CHUNK) -> slice:
    """The frames of chunk sf<k> of a reference-processed GTA-IM file: [1000k, 1000(k+1)), the last
    chunk taking the remainder. Files already holding only their chunk are used whole."""
    m = re.search(r"_sf(\d+)\.npz$", path.name)
    if m is None:
        return slice(0, n_frames)
    k, n_chunks = int(m.group(1)), n_frames // chunk
    if k >= n_chunks:
        return slice(0, n_frames)
    return slice(k * chunk, n_frames if k == n_chunks - 1 else (k + 1) * chunk)


def load_sequence(path, trim_gtaim_chunk: bool = True) -> MotionSequence:
    """Read one of our sequence files, or a reference-processed GTA-IM file (recognised by its
    `room` key)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as f:
            d = {k: f[k] for k in f.files}
    except (OSError, ValueError, zipfile.BadZipFile) as e:
        raise ValueError(f"cannot read sequence file {path}: {e}") from None
    for key in ("joints", "scene_points"):
        if key not in d:
            raise ValueError(f"{path} is not a sequence file: it has no {key!r} array "
                             f"(keys: {', '.join(sorted(d)) or 'none'})")
    if "skeleton" not in d and "room" in d:
        joints = np.asarray(d["joints"])
        span = _gtaim_chunk(path, len(joints)) if trim_gtaim_chunk else slice(0, len(joints))
        room = int(np.asarray(d["room"]).reshape(-1)[0])
        return MotionSequence(joints=joints[span].astype(np.float32), scene_points=d["scene_points"],
                              skeleton="gtaim21", fps=30.0, scene_id=f"r{room:03d}", name=path.stem)
    if "skeleton" not in d:
        raise ValueError(f"{path}: no 'skeleton' (our format) and no 'room' (GTA-IM): unknown file")
    names = d.get("behaviour_names")
    return MotionSequence(
        joints=d["joints"], scene_points=d["scene_points"], skeleton=str(d["skeleton"]),
        fps=float(d["fps"]) if "fps" in d else 30.0,
        scene_id=str(d["scene_id"]) if "scene_id" in d else path.stem,
        name=str(d["name"]) if "name" in d and str(d["name"]) else path.stem,
        contact_joint_point=d.get("contact_joint_point"), behaviour=d.get("behaviour"),
        behaviour_names=tuple(str(n) for n in names) if names is not None else None,
        solid_boxes=d.get("solid_boxes"), solid_kinds=d.get("solid_kinds"))


def _split_name(split: str) -> str:
    if split not in ("train", "test"):
        raise ValueError(f"split must be 'train' or 'test', not {split!r}")
    return split


def load_split(root, split: str) -> list[MotionSequence]:
    """All sequences of a data set's split, `<root>/<split>/*.npz` sorted: the synthetic world's train and
    test (`python -m model.data.synthetic`), real clips' train, val and test (`python -m model.data.cmu`)."""
    if split not in ("train", "val", "test"):
        raise ValueError(f"split must be 'train', 'val' or 'test', not {split!r}")
    folder = Path(root) / split
    files = sorted(folder.glob("*.npz"))
    if not files:
        raise FileNotFoundError(f"no sequence files in {folder}: generate them with "
                                f"`python -m model.data.synthetic --out {root}` (or `python -m model.data.cmu "
                                f"convert --out {root}` for real clips)")
    return [load_sequence(f) for f in files]


def load_gtaim(root, split: str, trim_chunks: bool = True) -> list[MotionSequence]:
    """Every reference-processed GTA-IM file in `root` whose room is in the paper's split."""
    rooms = GTAIM_TRAIN_ROOMS if _split_name(split) == "train" else GTAIM_TEST_ROOMS
    files = []
    for f in sorted(Path(root).glob("*.npz")):
        parts = f.stem.split("_")
        room = parts[1] if len(parts) > 1 else ""
        if room in rooms:
            files.append(f)
    if not files:
        raise FileNotFoundError(f"no GTA-IM files of rooms {', '.join(rooms)} in {root} (expected "
                                f"names like 2020-06-04-23-08-16_r013_sf0.npz)")
    return [load_sequence(f, trim_gtaim_chunk=trim_chunks) for f in files]


# ---------------------------------------------------------------------------------------------- PROX

_PLY_TYPES = {"char": "i1", "uchar": "u1", "int8": "i1", "uint8": "u1", "short": "i2", "ushort": "u2",
              "int16": "i2", "uint16": "u2", "int": "i4", "uint": "u4", "int32": "i4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def read_ply_vertices(path) -> np.ndarray:
    """Vertex positions [N, 3] float64 of a PLY file (ascii or binary; faces are ignored)."""
    path = Path(path)
    with open(path, "rb") as f:
        if f.readline().strip() != b"ply":
            raise ValueError(f"{path} is not a PLY file")
        fmt, count, props, in_vertex = None, None, [], False
        while True:
            line = f.readline()
            if not line:
                raise ValueError(f"{path}: PLY header has no end_header")
            words = line.decode("ascii", "replace").split()
            if not words:
                continue
            if words[0] == "format":
                fmt = words[1]
            elif words[0] == "element":
                in_vertex = words[1] == "vertex"
                if in_vertex:
                    count = int(words[2])
                elif count is None:
                    raise ValueError(f"{path}: PLY elements before 'vertex' are not supported")
            elif words[0] == "property" and in_vertex:
                if words[1] == "list":
                    raise ValueError(f"{path}: list properties on vertices are not supported")
                props.append((words[2], _PLY_TYPES[words[1]]))
            elif words[0] == "end_header":
                break
        names = [p[0] for p in props]
        if count is None or not {"x", "y", "z"} <= set(names):
            raise ValueError(f"{path}: PLY has no vertex x, y, z")
        if fmt == "ascii":
            rows = [f.readline().split() for _ in range(count)]
            data = np.array(rows, float)
            return data[:, [names.index(c) for c in "xyz"]]
        order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt)
        if order is None:
            raise ValueError(f"{path}: unknown PLY format {fmt!r}")
        dtype = np.dtype([(n, order + t) for n, t in props])
        data = np.frombuffer(f.read(dtype.itemsize * count), dtype=dtype, count=count)
        return np.stack([data["x"], data["y"], data["z"]], -1).astype(np.float64)


def voxel_downsample(points: np.ndarray, size: float = 0.02) -> np.ndarray:
    """Mean of the points in each `size` voxel, [M, 3] float32 (as the GTA-IM clouds were made)."""
    if len(points) == 0:
        return np.zeros((0, 3), np.float32)
    keys = np.floor(points / size).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, inverse, points)
    return (sums / counts[:, None]).astype(np.float32)


def _y_up_to_z_up(p):
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], -1)


def load_prox(root, split: str, up_axis: str = "z", voxel: float = 0.02) -> list[MotionSequence]:
    """PROX recordings of the paper's split, from exported joint arrays (see the module docstring)."""
    root = Path(root)
    scenes = PROX_TRAIN_SCENES if _split_name(split) == "train" else PROX_TEST_SCENES
    files = sorted([*(root / "joints").glob("*.npy"), *(root / "joints").glob("*.npz")])
    files = [f for f in files if f.stem.split("_")[0] in scenes]
    if not files:
        raise FileNotFoundError(f"no PROX joint files of scenes {', '.join(scenes)} in {root / 'joints'}")
    clouds, out = {}, []
    for f in files:
        scene = f.stem.split("_")[0]
        if scene not in clouds:
            ply, npy = root / "scenes" / f"{scene}.ply", root / "scenes" / f"{scene}.npy"
            if ply.exists():
                pts = read_ply_vertices(ply)
            elif npy.exists():
                pts = np.load(npy).astype(np.float64)
            else:
                raise FileNotFoundError(f"PROX scene {scene}: neither {ply} nor {npy} exists")
            clouds[scene] = voxel_downsample(pts, voxel) if voxel else pts.astype(np.float32)
        frame, fps = "camera", 30.0
        if f.suffix == ".npz":
            with np.load(f, allow_pickle=False) as d:
                joints = np.asarray(d["joints"], np.float64)
                frame = str(d["frame"]) if "frame" in d.files else frame
                fps = float(d["fps"]) if "fps" in d.files else fps
        else:
            joints = np.load(f).astype(np.float64)
        if joints.ndim != 3 or joints.shape[1] < 22 or joints.shape[2] != 3:
            raise ValueError(f"{f}: joints must be [frames, >=22, 3] SMPL-X joints, got {joints.shape}")
        joints = joints[:, :SMPLX22.num_joints]
        if frame == "camera":
            cam = root / "cam2world" / f"{scene}.json"
            if not cam.exists():
                raise FileNotFoundError(f"{f} is in camera coordinates but {cam} is missing "
                                        f"(or save the joints with frame='world')")
            m = np.asarray(json.loads(cam.read_text()), float).reshape(4, 4)
            joints = joints @ m[:3, :3].T + m[:3, 3]
        elif frame != "world":
            raise ValueError(f"{f}: frame must be 'camera' or 'world', not {frame!r}")
        pts = clouds[scene]
        if up_axis == "y":
            joints, pts = _y_up_to_z_up(joints), _y_up_to_z_up(pts)
        elif up_axis != "z":
            raise ValueError(f"up_axis must be 'z' or 'y', not {up_axis!r}")
        out.append(MotionSequence(joints=joints, scene_points=pts, skeleton="smplx22", fps=fps,
                                  scene_id=scene, name=f.stem))
    return out
