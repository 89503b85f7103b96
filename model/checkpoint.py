"""Checkpoints that load without executing code.

The file layout is safetensors' (an 8-byte little-endian header length, a JSON header naming each
tensor's dtype, shape and byte range, then the raw little-endian bytes), read here with numpy and
json only, so loading needs nothing inside Blender beyond numpy (`read_arrays`; `read_checkpoint` gives
torch tensors) and never unpickles.
Our metadata (format version, which stage, config, skeleton, fps, P, T, sigma, radius, N) is one
JSON string under the header's "__metadata__".
"""
from __future__ import annotations

import json
import math
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .contact import ContactSpec

FORMAT_VERSION = 1
# The weights that ship with the extension (made by `make train`).
WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
DEFAULT_CONTACT_WEIGHTS = WEIGHTS_DIR / "contact_lite.safetensors"
DEFAULT_MOTION_WEIGHTS = WEIGHTS_DIR / "motion_lite.safetensors"
_META_KEY = "contact_forecast"
_MAX_HEADER = 100 * 1024 * 1024
_DTYPES = {"F32": np.float32, "F16": np.float16, "F64": np.float64, "I64": np.int64,
           "I32": np.int32, "U8": np.uint8, "BOOL": np.bool_}
_NAMES = {np.dtype(v): k for k, v in _DTYPES.items()}


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used; the message names the file and says why."""


@dataclass
class CheckpointMeta:
    stage: str                      # "contact" or "motion"
    config: dict                    # the network's config dataclass as a dict
    skeleton: str
    fps: float = 30.0
    past: int = 30
    future: int = 60
    # The model's ContactSpec, one key each in the file (as written since format version 1).
    sigma: float = ContactSpec.sigma
    radius: float = ContactSpec.radius
    num_points: int = 5000
    contact_distance: float = ContactSpec.contact_distance
    format_version: int = FORMAT_VERSION
    extra: dict = field(default_factory=dict)   # training provenance: data, epochs, command

    @property
    def contact(self) -> ContactSpec:
        """The contact constants the network was trained with."""
        return ContactSpec(sigma=self.sigma, radius=self.radius, contact_distance=self.contact_distance)

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def save_checkpoint(path: str | os.PathLike, state_dict: dict,
                    meta: CheckpointMeta) -> None:
    """Write tensors (torch or numpy) and metadata; the file is written beside and then renamed, never
    half-written."""
    header: dict = {"__metadata__": {_META_KEY: json.dumps(meta.to_dict(), sort_keys=True)}}
    blobs, offset = [], 0
    for name in sorted(state_dict):
        arr = state_dict[name]
        # torch tensors or numpy arrays (a checkpoint written without torch); both keep 0-d shapes
        arr = np.asarray(arr, order="C") if isinstance(arr, np.ndarray) else arr.detach().cpu().contiguous().numpy()
        if arr.dtype not in _NAMES:
            raise TypeError(f"cannot store tensor {name!r} of dtype {arr.dtype}")
        raw = arr.astype(arr.dtype.newbyteorder("<"), copy=False).tobytes()
        header[name] = {"dtype": _NAMES[arr.dtype], "shape": list(arr.shape),
                        "data_offsets": [offset, offset + len(raw)]}
        blobs.append(raw)
        offset += len(raw)
    head = json.dumps(header, separators=(",", ":")).encode()
    head += b" " * (-len(head) % 8)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(head)))
        f.write(head)
        for raw in blobs:
            f.write(raw)
    os.replace(tmp, path)


def _read_header(path: Path, data: bytes) -> tuple[dict, CheckpointMeta, int]:
    """(tensor entries, metadata, header size) from the first bytes of a checkpoint file."""
    def fail(why: str) -> CheckpointError:
        return CheckpointError(f"checkpoint {path}: {why}")
    # A safetensors file opens with its header's length (8 bytes, little-endian), then the header's "{":
    # the length's first bytes may read as a pickle's or a zip's opening, the "{" never does.
    if data[8:9] != b"{" and (data[:2] == b"PK" or data[:1] == b"\x80"):
        raise fail("is a pickle or torch.save file; Contact Forecast loads only its own "
                   ".safetensors checkpoints, which cannot run code. Re-export it with "
                   "model.checkpoint.save_checkpoint")
    if len(data) < 8:
        raise fail("is empty or truncated (no header)")
    (n,) = struct.unpack("<Q", data[:8])
    if n > _MAX_HEADER or 8 + n > len(data):
        raise fail("is truncated or not a checkpoint (header length out of range)")
    try:
        header = json.loads(data[8:8 + n])
        meta_json = header.pop("__metadata__")[_META_KEY]
        meta = CheckpointMeta(**json.loads(meta_json))
    except (ValueError, KeyError, TypeError) as e:
        raise fail(f"has no readable Contact Forecast header ({e})") from None
    if meta.format_version > FORMAT_VERSION:
        raise fail(f"has format version {meta.format_version}; this version reads up to "
                   f"{FORMAT_VERSION}: update the extension")
    problem = header_problem(meta)
    if problem:
        raise fail(problem)
    return header, meta, n


# What a header may say, before anything is allocated from it: (name, low, high, whole number).
HEADER_RANGES = (("fps", 1.0, 1000.0, False), ("past", 1, 600, True), ("future", 1, 600, True),
                 ("sigma", 1e-4, 10.0, False), ("radius", 1e-3, 100.0, False), ("num_points", 1, 100_000, True),
                 ("contact_distance", 0.0, 10.0, False))
CONFIG_MAX = 4096          # any size in a network config (channels, hidden units, DCT terms, points)
VOXEL_MAX = 128            # a voxel grid's resolution: 128³ cells per channel is already 2 M


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def header_problem(meta: CheckpointMeta) -> str:
    """Why the header's values cannot be those of a network this code runs ("" when they can)."""
    if meta.stage not in ("contact", "motion"):
        return f"stage is {meta.stage!r}, not \"contact\" or \"motion\""
    for name, low, high, whole in HEADER_RANGES:
        v = getattr(meta, name)
        if not _number(v) or not math.isfinite(v) or not low <= v <= high or (whole and v != int(v)):
            kind = "a whole number" if whole else "a number"
            return f"{name} is {v!r}; it must be {kind} from {low:g} to {high:g}"
    if not isinstance(meta.config, dict):
        return "config is not an object"

    def sizes(value, path):
        if isinstance(value, dict):
            for k, v in value.items():
                yield from sizes(v, f"{path}.{k}")
        elif isinstance(value, (list, tuple)):
            for i, v in enumerate(value):
                yield from sizes(v, f"{path}[{i}]")
        elif _number(value):
            yield path, value
    for path, v in sizes(meta.config, "config"):
        if not math.isfinite(v) or not 0 <= v <= CONFIG_MAX:
            return f"{path} is {v!r}; network sizes must lie from 0 to {CONFIG_MAX}"
    for key, where in (("sa_blocks", 0), ("fp_blocks", 1)):
        for i, block in enumerate(meta.config.get(key) or ()):
            conv = block[where] if isinstance(block, (list, tuple)) and len(block) > where else None
            if isinstance(conv, (list, tuple)) and len(conv) > 2 and _number(conv[2]) and conv[2] > VOXEL_MAX:
                return f"config.{key}[{i}] has a voxel resolution of {conv[2]!r}; at most {VOXEL_MAX}"
    return ""


def _read_bytes(path: Path, limit: int | None = None) -> bytes:
    try:
        with open(path, "rb") as f:
            return f.read() if limit is None else f.read(limit)
    except OSError as e:
        raise CheckpointError(f"checkpoint {path}: cannot be read ({e.strerror or e})") from None


def read_meta(path: str | os.PathLike) -> CheckpointMeta:
    """Only the metadata (reads the header, needs no torch): for showing P, T, sigma… in a UI."""
    path = Path(path)
    head = _read_bytes(path, 9)
    if head[8:9] == b"{":                          # a header follows its length: read that much
        (n,) = struct.unpack("<Q", head[:8])
        head = _read_bytes(path, 8 + min(n, _MAX_HEADER))
    return _read_header(path, head)[1]


def read_arrays(path: str | os.PathLike) -> tuple[dict, CheckpointMeta]:
    """Read arrays (numpy, name -> array, native byte order) and metadata, checking the layout;
    raise CheckpointError naming the file. Needs no torch."""
    path = Path(path)

    def fail(why: str) -> CheckpointError:
        return CheckpointError(f"checkpoint {path}: {why}")
    data = _read_bytes(path)
    header, meta, n = _read_header(path, data)
    body = memoryview(data)[8 + n:]
    arrays = {}
    for name, info in header.items():
        try:
            dtype = np.dtype(_DTYPES[info["dtype"]]).newbyteorder("<")
            start, end = info["data_offsets"]
            shape = tuple(int(s) for s in info["shape"])
        except (KeyError, TypeError, ValueError):
            raise fail(f"tensor {name!r} has a malformed entry") from None
        if end > len(body) or start < 0 or end < start:
            raise fail(f"is truncated (tensor {name!r} ends past the end of the file)")
        count = int(np.prod(shape)) if shape else 1
        if count * dtype.itemsize != end - start:
            raise fail(f"tensor {name!r}: shape {list(shape)} does not match its byte range")
        arrays[name] = np.frombuffer(body[start:end], dtype=dtype).reshape(shape).astype(dtype.newbyteorder("="))
    return arrays, meta


def read_checkpoint(path: str | os.PathLike) -> tuple[dict, CheckpointMeta]:
    """`read_arrays` as torch tensors (name -> tensor) and metadata."""
    import torch
    arrays, meta = read_arrays(path)
    return {name: torch.from_numpy(arr) for name, arr in arrays.items()}, meta


def load_state(module, tensors: dict, path) -> None:
    """Load tensors into a module, with a clear error naming the file on any mismatch."""
    own = module.state_dict()
    missing = sorted(set(own) - set(tensors))
    unexpected = sorted(set(tensors) - set(own))
    wrong = [f"{k} {list(tensors[k].shape)} (expected {list(own[k].shape)})"
             for k in own if k in tensors and tensors[k].shape != own[k].shape]
    if missing or unexpected or wrong:
        parts = []
        if missing:
            parts.append(f"missing {', '.join(missing[:5])}")
        if unexpected:
            parts.append(f"unexpected {', '.join(unexpected[:5])}")
        if wrong:
            parts.append(f"wrong shapes {', '.join(wrong[:5])}")
        raise CheckpointError(f"checkpoint {path}: does not fit its network: {'; '.join(parts)}")
    module.load_state_dict(tensors)
