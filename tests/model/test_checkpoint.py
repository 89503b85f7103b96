import os
import pickle
from dataclasses import asdict

import numpy as np
import pytest
import torch

from model.checkpoint import CheckpointError, CheckpointMeta, read_arrays, read_checkpoint, read_meta, save_checkpoint
from model.contact import ContactSpec
from model.contact_net import ContactNetConfig
from model.forecaster import load_network
from model.motion_net import MotionNet, MotionNetConfig


def _save(path, cfg=None, skeleton="smplx22"):
    cfg = cfg or MotionNetConfig()
    net = MotionNet(cfg)
    meta = CheckpointMeta(stage="motion", config=cfg.to_dict(), skeleton=skeleton)
    save_checkpoint(path, net.state_dict(), meta)
    return net


def test_round_trip_keeps_every_tensor_and_the_metadata(tmp_path):
    p = tmp_path / "m.safetensors"
    net = _save(p)
    tensors, meta = read_checkpoint(p)
    for k, v in net.state_dict().items():
        assert torch.equal(tensors[k], v), k
    assert meta.stage == "motion" and meta.skeleton == "smplx22"
    assert (meta.past, meta.future, meta.fps, meta.sigma, meta.radius) == (30, 60, 30.0, 0.2, 2.5)
    loaded, _ = load_network(p, "motion")
    x = torch.randn(2, 30, 66)
    c = torch.zeros(2, 60, 22, 4)
    net.eval()
    assert torch.equal(loaded(x, c)[0], net(x, c)[0])


def test_the_file_is_readable_as_plain_safetensors_layout(tmp_path):
    p = tmp_path / "m.safetensors"
    _save(p)
    import json
    import struct
    raw = p.read_bytes()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8:8 + n])
    assert "__metadata__" in header and header["x_enc.weight"]["dtype"] == "F32"


def test_wrong_skeleton_is_refused_with_the_file_name(tmp_path):
    p = tmp_path / "gta.safetensors"
    _save(p, MotionNetConfig(num_joints=21, root=14), skeleton="gtaim21")
    with pytest.raises(CheckpointError, match=r"gta\.safetensors.*gtaim21"):
        load_network(p, "motion", skeleton="smplx22")


def test_wrong_stage_is_refused(tmp_path):
    p = tmp_path / "m.safetensors"
    _save(p)
    with pytest.raises(CheckpointError, match="contact network was expected"):
        load_network(p, "contact")


def test_shapes_that_do_not_fit_the_config_are_refused(tmp_path):
    p = tmp_path / "m.safetensors"
    net = MotionNet(MotionNetConfig(nh_rnn=64))
    meta = CheckpointMeta(stage="motion", config=MotionNetConfig().to_dict(), skeleton="smplx22")
    save_checkpoint(p, net.state_dict(), meta)
    with pytest.raises(CheckpointError, match=r"m\.safetensors.*wrong shapes"):
        load_network(p, "motion")


def test_truncated_file_is_refused(tmp_path):
    p = tmp_path / "m.safetensors"
    _save(p)
    raw = p.read_bytes()
    p.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(CheckpointError, match="truncated"):
        read_checkpoint(p)
    p.write_bytes(raw[:5])
    with pytest.raises(CheckpointError, match="truncated"):
        read_checkpoint(p)


def test_garbage_and_missing_files_are_refused(tmp_path):
    p = tmp_path / "junk.safetensors"
    p.write_bytes(b"\x10\x00\x00\x00\x00\x00\x00\x00not json at all!")
    with pytest.raises(CheckpointError, match="junk.safetensors"):
        read_checkpoint(p)
    with pytest.raises(CheckpointError, match="cannot be read"):
        read_checkpoint(tmp_path / "nope.safetensors")


class _Exploit:
    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_a_malicious_pickle_is_refused_and_never_runs(tmp_path):
    marker = tmp_path / "pwned"
    _Exploit.marker = str(marker)
    for name, writer in (("evil.pkl", lambda f: pickle.dump(_Exploit(), f)),
                         ("evil.pt", lambda f: torch.save({"x": _Exploit()}, f))):
        p = tmp_path / name
        with open(p, "wb") as f:
            writer(f)
        with pytest.raises(CheckpointError, match="pickle"):
            read_checkpoint(p)
    assert not marker.exists()


def test_a_header_whose_length_opens_like_a_pickle_or_a_zip_is_read(tmp_path):
    """Before: a header of 0x..80 bytes (its length's first byte a pickle's opening) was refused as a
    pickle; its length depends on the metadata, so a training run's temporary path decided it."""
    p = tmp_path / "m.safetensors"

    def save(k: int) -> int:                            # the header's length with a note of k characters
        meta = CheckpointMeta(stage="motion", config={}, skeleton="smplx22", extra={"note": "x" * k})
        save_checkpoint(p, {"w": np.arange(3, dtype=np.float32)}, meta)
        return int.from_bytes(p.read_bytes()[:8], "little")

    for opening, length in ((b"\x80", 0x180), (b"PK", 0x4B50)):
        k = length - save(0)
        assert save(k) == length and p.read_bytes().startswith(opening)
        arrays, read = read_arrays(p)
        assert np.array_equal(arrays["w"], [0, 1, 2]) and read.extra["note"] == "x" * k
        assert read_meta(p).extra["note"] == "x" * k


def test_a_newer_format_version_asks_for_an_update(tmp_path):
    p = tmp_path / "m.safetensors"
    cfg = MotionNetConfig()
    meta = CheckpointMeta(stage="motion", config=cfg.to_dict(), skeleton="smplx22", format_version=99)
    save_checkpoint(p, MotionNet(cfg).state_dict(), meta)
    with pytest.raises(CheckpointError, match="update"):
        read_checkpoint(p)


def test_read_meta_gives_the_metadata_from_the_header_alone(tmp_path):
    p = tmp_path / "m.safetensors"
    _save(p)
    meta = read_meta(p)
    assert meta.stage == "motion" and meta.num_points == 5000 and meta.config["nh_rnn"] == 128
    p.write_bytes(p.read_bytes()[:200])            # cut inside the header
    with pytest.raises(CheckpointError, match="m.safetensors"):
        read_meta(p)


def test_the_checkpoint_module_imports_without_torch():
    import subprocess
    import sys
    code = ("import sys; sys.modules['torch'] = None\n"
            "import model.checkpoint as c; print(c.FORMAT_VERSION)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=str(__import__('pathlib').Path(__file__).resolve().parents[2]))
    assert out.returncode == 0, out.stderr


def test_the_contact_spec_travels_in_the_checkpoint(tmp_path):
    spec = ContactSpec(sigma=0.15, radius=2.0, contact_distance=0.25)
    p = tmp_path / "m.safetensors"
    cfg = MotionNetConfig()
    save_checkpoint(p, MotionNet(cfg).state_dict(),
                    CheckpointMeta(stage="motion", config=cfg.to_dict(), skeleton="smplx22", **asdict(spec)))
    assert read_meta(p).contact == spec
    assert CheckpointMeta(stage="motion", config={}, skeleton="smplx22").contact == ContactSpec()


def test_a_contact_config_that_still_carries_sigma_loads():
    # Checkpoints written before ContactSpec (the shipped ones among them) keep sigma in the config too.
    config = ContactNetConfig.lite().to_dict() | {"sigma": 0.2}
    assert ContactNetConfig.from_dict(config) == ContactNetConfig.lite()


@pytest.mark.parametrize("change, message", [
    ({"num_points": 10 ** 9}, r"num_points is 1000000000; it must be a whole number from 1 to 100000"),
    ({"sigma": 0.0}, r"sigma is 0.0; it must be a number from 0.0001 to 10"),
    ({"sigma": float("nan")}, r"sigma is nan"),
    ({"past": 2.5}, r"past is 2.5; it must be a whole number"),
    ({"config": {**MotionNetConfig().to_dict(), "nh_rnn": 200000}}, r"config.nh_rnn is 200000"),
    ({"config": {**ContactNetConfig.lite().to_dict(), "sa_blocks": [[[32, 1, 4096], None]]}},
     r"config.sa_blocks\[0\]\[0\]\[2\] is 4096|voxel resolution of 4096"),
])
def test_header_values_out_of_range_are_refused_before_anything_is_built(tmp_path, change, message):
    """Before: num_points = 1e9 allocated until the process was killed; sigma = 0 raised
    ZeroDivisionError; nh_rnn = 200000 asked for 480 GB."""
    p = tmp_path / "bad.safetensors"
    cfg = MotionNetConfig()
    meta = CheckpointMeta(stage="motion", config=cfg.to_dict(), skeleton="smplx22")
    save_checkpoint(p, MotionNet(cfg).state_dict(), meta)
    raw = p.read_bytes()
    n = int.from_bytes(raw[:8], "little")
    import json
    header = json.loads(raw[8:8 + n])
    values = json.loads(header["__metadata__"]["contact_forecast"])
    values.update(change)
    header["__metadata__"]["contact_forecast"] = json.dumps(values)
    head = json.dumps(header).encode()
    head += b" " * (-len(head) % 8)
    p.write_bytes(len(head).to_bytes(8, "little") + head + raw[8 + n:])
    for read in (read_meta, read_checkpoint):
        with pytest.raises(CheckpointError, match=f"{p.name}.*({message})"):
            read(p)


def test_numpy_arrays_are_written_as_tensors_are_0d_ones_too(tmp_path):
    from model.checkpoint import read_arrays
    p = tmp_path / "n.safetensors"
    state = {"w": np.arange(6, dtype=np.float32).reshape(2, 3), "bn.num_batches_tracked": np.zeros((), np.int64)}
    save_checkpoint(p, state, CheckpointMeta(stage="motion", config=MotionNetConfig().to_dict(), skeleton="smplx22"))
    arrays, _ = read_arrays(p)
    assert arrays["bn.num_batches_tracked"].shape == () and np.array_equal(arrays["w"], state["w"])
