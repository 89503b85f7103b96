"""The numpy point-voxel operators choose what the torch ones choose, and compute what they compute."""
import numpy as np
import pytest

from model.engine import pointops as npo

torch = pytest.importorskip("torch")
from model import pointops as tpo  # noqa: E402


def channels_first(x: np.ndarray):
    return torch.from_numpy(np.ascontiguousarray(x.T))[None]


@pytest.mark.parametrize("m", [256, 64])
def test_furthest_point_sampling_picks_the_same_points(scene, m):
    _, pts = scene
    got = npo.furthest_point_sample(pts, m)
    want = tpo.furthest_point_sample(channels_first(pts), m)[0].numpy()
    assert np.array_equal(got, want)
    assert len(set(got.tolist())) == m


def test_furthest_point_sampling_of_repeated_points_keeps_the_first_copy():
    pts = np.random.default_rng(0).uniform(-1, 1, (300, 3)).astype(np.float32)
    pts = np.concatenate([pts, pts[:100]])                       # the top-up repeats points
    got = npo.furthest_point_sample(pts, 64)
    assert np.array_equal(got, tpo.furthest_point_sample(channels_first(pts), 64)[0].numpy())
    assert got.max() < 300


@pytest.mark.parametrize("radius, k", [(0.25, 32), (0.5, 32), (0.05, 8)])
def test_ball_query_finds_the_same_neighbours(scene, radius, k):
    _, pts = scene
    centers = pts[npo.furthest_point_sample(pts, 256)]
    got = npo.ball_query(centers, pts, radius, k)
    want = tpo.ball_query(channels_first(centers), channels_first(pts), radius, k)[0].numpy()
    assert np.array_equal(got, want)


def test_ball_query_of_a_centre_with_no_points_near_gives_zeros():
    pts = np.random.default_rng(4).uniform(-1, 1, (50, 3)).astype(np.float32)
    centers = np.concatenate([pts[:3], np.full((2, 3), 9.0, np.float32)])
    got = npo.ball_query(centers, pts, 0.3, 8)
    want = tpo.ball_query(channels_first(centers), channels_first(pts), 0.3, 8)[0].numpy()
    assert np.array_equal(got, want) and not got[3:].any()


def test_ball_query_with_fewer_points_than_neighbours_pads_with_the_first():
    pts = np.random.default_rng(3).uniform(-1, 1, (10, 3)).astype(np.float32)
    got = npo.ball_query(pts[:4], pts, 0.6, 32)
    want = tpo.ball_query(channels_first(pts[:4]), channels_first(pts), 0.6, 32)[0].numpy()
    assert got.shape == (4, 32) and np.array_equal(got, want)


@pytest.mark.parametrize("r", [8, 16])
def test_voxel_averages_and_trilinear_values_match(scene, r):
    _, pts = scene
    feats = np.random.default_rng(r).normal(size=(len(pts), 5)).astype(np.float32)
    u = npo.normalize_coords(pts, r)
    tu = tpo.normalize_coords(channels_first(pts), r)
    assert np.array_equal(u, tu[0].numpy().T)                         # the same voxel for every point
    cells, means = npo.voxelize((feats[:, :2], np.asfortranarray(feats[:, 2:])), u, r)
    grid = tpo.avg_voxelize(channels_first(feats), tu, r)[0].numpy()      # [C, R, R, R]
    dense = np.zeros((r ** 3, 5), np.float32)
    dense[cells] = means
    assert np.abs(dense - grid.reshape(5, -1).T).max() < 1e-5
    values = np.random.default_rng(9).normal(size=(r, r, r, 5)).astype(np.float32)
    got = npo.trilinear_devoxelize(values, u)
    want = tpo.trilinear_devoxelize(torch.from_numpy(values.transpose(3, 0, 1, 2).copy())[None], tu, r)[0]
    assert np.abs(got - want.numpy().T).max() < 1e-5


@pytest.mark.parametrize("occupied", [20, 512])
def test_both_convolutions_are_torchs_conv3d(occupied):
    g = np.random.default_rng(occupied)
    r, c_in, c_out = 8, 6, 4
    grid = np.zeros((r ** 3, c_in), np.float32)
    cells = np.sort(g.choice(r ** 3, occupied, replace=False))
    grid[cells] = g.normal(size=(occupied, c_in))
    weight = g.normal(size=(c_out, c_in, 3, 3, 3)).astype(np.float32)
    bias = g.normal(size=c_out).astype(np.float32)
    want = torch.nn.functional.conv3d(torch.from_numpy(grid.reshape(r, r, r, c_in).transpose(3, 0, 1, 2).copy())[None],
                                      torch.from_numpy(weight), torch.from_numpy(bias), padding=1)[0]
    want = want.numpy().transpose(1, 2, 3, 0)
    sparse = npo.conv3d_sparse(cells, grid[cells], npo.conv_weight(weight, "scatter"), bias, r)
    dense = npo.conv3d_dense(grid.reshape(r, r, r, c_in), npo.conv_weight(weight, "dense"), bias)
    assert np.abs(sparse - want).max() < 1e-4
    assert np.abs(dense - want).max() < 1e-4


def test_three_nearest_neighbour_interpolation_matches(scene):
    _, pts = scene
    coarse = pts[npo.furthest_point_sample(pts, 64)]
    feats = np.random.default_rng(5).normal(size=(64, 7)).astype(np.float32)
    got = npo.three_nn_interpolate(pts, coarse, feats)
    want = tpo.three_nn_interpolate(channels_first(pts), channels_first(coarse), channels_first(feats))[0].numpy().T
    assert np.abs(got - want).max() < 1e-5
    two = npo.three_nn_interpolate(pts, coarse[:2], feats[:2])
    want = tpo.three_nn_interpolate(channels_first(pts), channels_first(coarse[:2]), channels_first(feats[:2]))
    assert np.abs(two - want[0].numpy().T).max() < 1e-5


def test_large_clouds_are_queried_in_chunks_with_the_same_answers(monkeypatch, demo_scene):
    _, pts = demo_scene
    centers = pts[npo.furthest_point_sample(pts, 256)]
    feats = np.random.default_rng(6).normal(size=(256, 4)).astype(np.float32)
    whole = npo.ball_query(centers, pts, 0.25, 32), npo.three_nn_interpolate(pts, centers, feats)
    monkeypatch.setattr(npo, "CHUNK", 5000)                     # 2 centres, 19 fine points a chunk
    chunked = npo.ball_query(centers, pts, 0.25, 32), npo.three_nn_interpolate(pts, centers, feats)
    assert np.array_equal(whole[0], chunked[0]) and np.array_equal(whole[1], chunked[1])
