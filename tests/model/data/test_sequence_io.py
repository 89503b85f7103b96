"""Readers for the paper's datasets (issue 3, §5), on small fixture files made here."""
from __future__ import annotations

import json

import numpy as np
import pytest

from model.data.sequence_io import load_gtaim, load_prox, load_sequence, read_ply_vertices, voxel_downsample


def _gtaim_file(folder, recording, room, chunk, frames, seed=0):
    """A file as the reference preprocessing writes it: the whole recording's float64 joints."""
    rng = np.random.default_rng(seed)
    joints = np.cumsum(rng.normal(0, 0.01, (frames, 21, 3)), 0) + (0, 0, 1.0)
    path = folder / f"{recording}_r{room:03d}_sf{chunk}.npz"
    np.savez_compressed(path, joints=joints, scene_points=rng.uniform(-2, 2, (500, 3)).astype(np.float32),
                        scene_colors=rng.integers(0, 255, (500, 3), dtype=np.uint8), room=room)
    return path, joints


@pytest.fixture
def gtaim(tmp_path):
    files = {}
    for rec, room, chunks, frames in (("2020-06-04-23-08-16", 1, 2, 2100), ("2020-06-09-17-07-56", 3, 1, 1200),
                                      ("2020-06-10-11-01-02", 6, 1, 1000), ("2020-05-20-21-13-13", 10, 1, 1500),
                                      ("2020-05-21-12-00-00", 11, 1, 1100), ("2020-05-22-13-00-00", 13, 1, 1050),
                                      ("2020-05-23-14-00-00", 5, 1, 1000)):
        for k in range(chunks):
            files[(room, k)] = _gtaim_file(tmp_path, rec, room, k, frames, seed=room)
    return tmp_path, files


def test_gtaim_train_split_is_rooms_1_2_3_6_and_every_file_is_loaded(gtaim):
    folder, _ = gtaim
    train = load_gtaim(folder, "train")
    assert sorted(s.scene_id for s in train) == ["r001", "r001", "r003", "r006"]   # not just one file
    assert all(s.skeleton == "gtaim21" and s.fps == 30.0 for s in train)


def test_gtaim_test_split_is_rooms_10_11_13(gtaim):
    folder, _ = gtaim
    assert sorted(s.scene_id for s in load_gtaim(folder, "test")) == ["r010", "r011", "r013"]


def test_gtaim_joints_become_float32_and_pair_with_their_own_chunk(gtaim):
    folder, files = gtaim
    (p0, joints), (p1, _) = files[(1, 0)], files[(1, 1)]
    first, second = load_sequence(p0), load_sequence(p1)
    assert first.joints.dtype == np.float32 and first.scene_points.dtype == np.float32
    # Chunk 0 holds frames [0, 1000); the last chunk also takes the remainder.
    assert first.frames == 1000 and second.frames == 1100
    np.testing.assert_allclose(second.joints, joints[1000:], atol=1e-6)
    # The reference behaviour (whole recording with every chunk) stays available.
    assert load_sequence(p0, trim_gtaim_chunk=False).frames == 2100


def test_gtaim_folder_without_split_rooms_is_a_clear_error(tmp_path):
    _gtaim_file(tmp_path, "2020-01-01-00-00-00", 5, 0, 1000)
    with pytest.raises(FileNotFoundError, match="r001"):
        load_gtaim(tmp_path, "train")


def _write_binary_ply(path, xyz):
    header = ("ply\nformat binary_little_endian 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
              "property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
              "element face 1\nproperty list uchar int vertex_indices\nend_header\n" % len(xyz))
    rec = np.zeros(len(xyz), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")])
    rec["x"], rec["y"], rec["z"] = xyz.T
    face = np.array([3], np.uint8).tobytes() + np.array([0, 1, 2], "<i4").tobytes()
    path.write_bytes(header.encode() + rec.tobytes() + face)


def _write_ascii_ply(path, xyz):
    lines = ["ply", "format ascii 1.0", f"element vertex {len(xyz)}", "property float nx", "property float x",
             "property float y", "property float z", "end_header"]
    lines += [f"0 {x} {y} {z}" for x, y, z in xyz]
    path.write_text("\n".join(lines) + "\n")


def test_ply_vertices_read_from_binary_and_ascii_files(tmp_path):
    xyz = np.array([[0, 0, 0], [1, 2, 3], [0.5, -1, 2.25]], float)
    _write_binary_ply(tmp_path / "b.ply", xyz)
    _write_ascii_ply(tmp_path / "a.ply", xyz)
    np.testing.assert_allclose(read_ply_vertices(tmp_path / "b.ply"), xyz, atol=1e-6)
    np.testing.assert_allclose(read_ply_vertices(tmp_path / "a.ply"), xyz, atol=1e-6)


def test_voxel_downsample_keeps_one_mean_point_per_2cm_cell():
    p = np.array([[0.001, 0.001, 0.001], [0.019, 0.001, 0.001], [0.05, 0.05, 0.05]])
    out = voxel_downsample(p, 0.02)
    assert len(out) == 2 and out.dtype == np.float32
    assert np.allclose(sorted(out[:, 0]), [0.01, 0.05])


@pytest.fixture
def prox(tmp_path):
    for d in ("scenes", "cam2world", "joints"):
        (tmp_path / d).mkdir()
    rng = np.random.default_rng(0)
    floor = np.c_[rng.uniform(0, 3, (4000, 2)), np.zeros(4000)]
    _write_binary_ply(tmp_path / "scenes" / "MPH16.ply", floor)
    _write_ascii_ply(tmp_path / "scenes" / "N0Sofa.ply", floor[:200])
    # Camera 2 m up, looking along +y, camera axes (x right, y down, z forward).
    rot = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float)
    cam2world = np.eye(4)
    cam2world[:3, :3], cam2world[:3, 3] = rot, (0.5, -1.0, 2.0)
    (tmp_path / "cam2world" / "MPH16.json").write_text(json.dumps(cam2world.tolist()))
    world = np.tile(np.array([1.0, 1.5, 0.9]), (50, 25, 1)) + rng.normal(0, 0.05, (50, 25, 3))
    camera = (world - cam2world[:3, 3]) @ rot           # inverse of x_w = R x_c + t
    np.save(tmp_path / "joints" / "MPH16_00157_01.npy", camera)
    np.savez(tmp_path / "joints" / "N0Sofa_00034_02.npz", joints=world[:40], frame="world")
    return tmp_path, world


def test_prox_test_split_reads_camera_frame_joints_into_the_scene_frame(prox):
    root, world = prox
    seqs = load_prox(root, "test")
    assert [s.name for s in seqs] == ["MPH16_00157_01"]
    s = seqs[0]
    assert s.skeleton == "smplx22" and s.joints.shape == (50, 22, 3) and s.joints.dtype == np.float32
    np.testing.assert_allclose(s.joints, world[:, :22], atol=1e-5)
    assert s.scene_id == "MPH16" and np.abs(s.scene_points[:, 2]).max() < 1e-6
    assert len(s.scene_points) < 4000                    # voxel-averaged to 2 cm


def test_prox_train_split_reads_world_frame_npz_and_ascii_scans(prox):
    root, world = prox
    (s,) = load_prox(root, "train")
    assert s.scene_id == "N0Sofa" and s.frames == 40
    np.testing.assert_allclose(s.joints, world[:40, :22], atol=1e-5)


def test_prox_joints_in_camera_frame_without_cam2world_is_a_clear_error(prox):
    root, _ = prox
    (root / "cam2world" / "MPH16.json").unlink()
    with pytest.raises(FileNotFoundError, match="cam2world"):
        load_prox(root, "test")


def test_prox_y_up_data_is_turned_z_up(prox):
    root, world = prox
    (s,) = load_prox(root, "train", up_axis="y")
    np.testing.assert_allclose(s.joints[..., 2], world[:40, :22, 1], atol=1e-5)
