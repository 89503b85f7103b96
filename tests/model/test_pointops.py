"""Point-voxel operators against brute-force numpy references (docs/method.md §5)."""
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from model import pointops


@pytest.fixture
def rng():
    return np.random.default_rng(0)


def cloud(rng, b, n, scale=2.0):
    """[B, 3, N] float32 points in a (2*scale)-metre cube."""
    return rng.uniform(-scale, scale, size=(b, 3, n)).astype(np.float32)


def test_normalize_coords_maps_the_bounding_sphere_into_the_grid(rng):
    c = cloud(rng, 2, 500) + np.array([5.0, -3.0, 1.0], np.float32)[None, :, None]
    r = 16
    u = pointops.normalize_coords(torch.from_numpy(c), r).numpy()
    for b in range(2):
        centred = c[b] - c[b].mean(axis=1, keepdims=True)
        radius = np.linalg.norm(centred, axis=0).max()
        expect = np.clip((centred / (2 * radius) + 0.5) * r, 0, r - 1)
        np.testing.assert_allclose(u[b], expect, rtol=1e-5, atol=1e-4)
    assert u.min() >= 0 and u.max() <= r - 1


def test_normalize_coords_puts_a_degenerate_cloud_at_the_grid_centre():
    c = torch.full((1, 3, 10), 1.5)
    u = pointops.normalize_coords(c, 8)
    assert torch.isfinite(u).all()
    torch.testing.assert_close(u, torch.full_like(u, 4.0))


def test_avg_voxelize_averages_the_features_of_each_voxel(rng):
    b, c, n, r = 2, 5, 400, 4
    u = rng.uniform(0, r - 1, size=(b, 3, n)).astype(np.float32)
    feats = rng.normal(size=(b, c, n)).astype(np.float32)
    grid = pointops.avg_voxelize(torch.from_numpy(feats), torch.from_numpy(u), r).numpy()
    expect = np.zeros((b, c, r, r, r), np.float32)
    for bi in range(b):
        v = np.round(u[bi]).astype(int)                        # numpy also rounds half to even
        for x in range(r):
            for y in range(r):
                for z in range(r):
                    inside = (v[0] == x) & (v[1] == y) & (v[2] == z)
                    if inside.any():
                        expect[bi, :, x, y, z] = feats[bi][:, inside].mean(axis=1)
    np.testing.assert_allclose(grid, expect, rtol=1e-5, atol=1e-6)


def test_avg_voxelize_leaves_empty_voxels_zero():
    u = torch.tensor([[[0.0, 0.2], [0.0, 0.1], [0.0, 0.3]]])   # both points in voxel (0, 0, 0)
    grid = pointops.avg_voxelize(torch.tensor([[[2.0, 4.0]]]), u, 3)
    assert grid[0, 0, 0, 0, 0] == 3.0
    assert grid.abs().sum() == 3.0


def test_avg_voxelize_divides_the_gradient_by_the_voxel_count():
    u = torch.tensor([[[0.0, 0.1, 0.2, 2.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]]])
    feats = torch.ones(1, 1, 4, requires_grad=True)
    pointops.avg_voxelize(feats, u, 3).sum().backward()
    torch.testing.assert_close(feats.grad, torch.tensor([[[1 / 3, 1 / 3, 1 / 3, 1.0]]]))


def reference_devoxelize(grid, u):
    """Numpy trilinear devoxelisation with the reference kernel's `f > 0` upper-corner rule."""
    b, c = grid.shape[:2]
    out = np.zeros((b, c, u.shape[2]), np.float64)
    for bi in range(b):
        for i in range(u.shape[2]):
            lo = np.floor(u[bi, :, i]).astype(int)
            f = u[bi, :, i] - lo
            hi = np.where(f > 0, lo + 1, lo)
            for corner in np.ndindex(2, 2, 2):
                idx = [hi[a] if corner[a] else lo[a] for a in range(3)]
                w = np.prod([f[a] if corner[a] else 1 - f[a] for a in range(3)])
                out[bi, :, i] += w * grid[bi, :, idx[0], idx[1], idx[2]]
    return out


def test_trilinear_devoxelize_matches_the_reference_rule_on_random_points(rng):
    r = 5
    grid = rng.normal(size=(2, 3, r, r, r)).astype(np.float32)
    u = rng.uniform(0, r - 1, size=(2, 3, 200)).astype(np.float32)
    u[:, :, :10] = np.round(u[:, :, :10])                         # on voxel centres
    u[0, :, 10] = r - 1                                            # the far corner (f = 0)
    got = pointops.trilinear_devoxelize(torch.from_numpy(grid), torch.from_numpy(u), r).numpy()
    np.testing.assert_allclose(got, reference_devoxelize(grid, u), rtol=1e-5, atol=1e-5)


def test_trilinear_devoxelize_weights_at_known_positions():
    r = 3
    grid = torch.arange(27, dtype=torch.float32).view(1, 1, r, r, r)   # value = 9x + 3y + z
    u = torch.tensor([[[1.0, 0.5, 0.25, 2.0], [2.0, 0.0, 0.5, 2.0], [0.0, 0.0, 0.75, 2.0]]])
    got = pointops.trilinear_devoxelize(grid, u, r)[0, 0]
    # the grid is linear in (x, y, z), so trilinear interpolation reproduces it exactly
    torch.testing.assert_close(got, torch.tensor([15.0, 4.5, 4.5, 26.0]))


def test_trilinear_devoxelize_equals_grid_sample_with_zyx_axes(rng):
    r = 6
    grid = torch.from_numpy(rng.normal(size=(2, 4, r, r, r)).astype(np.float32))
    u = torch.from_numpy(rng.uniform(0, r - 1, size=(2, 3, 300)).astype(np.float32))
    sample_at = torch.stack([u[:, 2], u[:, 1], u[:, 0]], dim=-1) * (2 / (r - 1)) - 1
    expect = F.grid_sample(grid, sample_at.view(2, 1, 1, 300, 3), mode="bilinear",
                           align_corners=True).view(2, 4, 300)
    torch.testing.assert_close(pointops.trilinear_devoxelize(grid, u, r), expect,
                               rtol=1e-5, atol=1e-5)


def reference_fps(points, m):
    """points [3, N] float32: the sequential loop with float32 squared distances."""
    dist = np.full(points.shape[1], 1e38, np.float32)
    picked = [0]
    for _ in range(m - 1):
        d = points - points[:, picked[-1]:picked[-1] + 1]
        dist = np.minimum(dist, d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        picked.append(int(np.argmax(dist)))                       # first maximum
    return picked


def test_furthest_point_sample_matches_a_numpy_loop_from_index_0(rng):
    c = cloud(rng, 3, 1000)
    got = pointops.furthest_point_sample(torch.from_numpy(c), 64).numpy()
    for b in range(3):
        assert got[b, 0] == 0
        assert got[b].tolist() == reference_fps(c[b], 64)
    assert len(set(got[0].tolist())) == 64


def test_furthest_point_sample_breaks_ties_to_the_lowest_index():
    # points 1, 2 and 3 are all 1 m from point 0; after picking 1, points 2 and 3 tie again at 1 m
    c = torch.tensor([[[0.0, 1.0, -1.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]]])
    assert pointops.furthest_point_sample(c, 3).tolist() == [[0, 1, 2]]


def reference_ball_query(centers, points, radius, k):
    """centers [3, M], points [3, N] -> [M, K]: first K in index order strictly inside."""
    out = np.zeros((centers.shape[1], k), np.int64)
    for m in range(centers.shape[1]):
        d = points - centers[:, m:m + 1]
        found = np.flatnonzero(d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < radius * radius)[:k]
        if len(found):
            out[m] = np.concatenate([found, np.full(k - len(found), found[0])])
    return out


def test_ball_query_takes_the_first_k_in_index_order(rng):
    c = cloud(rng, 2, 600, scale=1.0)
    centers = c[:, :, :50]
    got = pointops.ball_query(torch.from_numpy(centers), torch.from_numpy(c), 0.4, 16).numpy()
    for b in range(2):
        np.testing.assert_array_equal(got[b], reference_ball_query(centers[b], c[b], 0.4, 16))


def test_ball_query_pads_with_the_first_found_and_excludes_the_radius():
    # from the centre at x = 0: points at 0.3 (inside), 0.5 (on the sphere: out), 0.1 (inside)
    pts = torch.tensor([[[9.0, 0.3, 0.5, 0.1, 7.0]], [[0.0] * 5], [[0.0] * 5]]).view(1, 3, 5)
    center = torch.zeros(1, 3, 1)
    assert pointops.ball_query(center, pts, 0.5, 4).tolist() == [[[1, 3, 1, 1]]]


def test_ball_query_with_nothing_inside_gives_index_0():
    pts = torch.tensor([[[5.0, 6.0], [0.0, 0.0], [0.0, 0.0]]])
    assert pointops.ball_query(torch.zeros(1, 3, 1), pts, 1.0, 3).tolist() == [[[0, 0, 0]]]


def test_group_gathers_the_neighbour_features(rng):
    feats = rng.normal(size=(2, 4, 30)).astype(np.float32)
    idx = rng.integers(0, 30, size=(2, 5, 7))
    got = pointops.group(torch.from_numpy(feats), torch.from_numpy(idx)).numpy()
    expect = np.stack([feats[b][:, idx[b]] for b in range(2)])    # [B, C, M, K]
    np.testing.assert_array_equal(got, expect)


def test_group_relative_coords_subtracts_the_centre_in_metres(rng):
    c = cloud(rng, 1, 40)
    centers = c[:, :, [3, 9]]
    idx = np.array([[[3, 5, 6], [9, 0, 0]]])
    got = pointops.group_relative_coords(torch.from_numpy(c), torch.from_numpy(centers),
                                         torch.from_numpy(idx)).numpy()
    expect = c[0][:, idx[0]] - centers[0][:, :, None]
    np.testing.assert_allclose(got[0], expect, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(got[0, :, :, 0], 0.0)


def test_three_nn_interpolate_uses_inverse_squared_distance_weights(rng):
    fine = cloud(rng, 2, 200)
    coarse = cloud(rng, 2, 20)
    feats = rng.normal(size=(2, 6, 20)).astype(np.float32)
    got = pointops.three_nn_interpolate(*map(torch.from_numpy, (fine, coarse, feats))).numpy()
    for b in range(2):
        d2 = ((fine[b][:, :, None] - coarse[b][:, None, :]) ** 2).sum(axis=0)   # [Nf, Nc]
        near = np.argsort(d2, axis=1)[:, :3]
        inv = 1.0 / np.clip(np.take_along_axis(d2, near, axis=1), 1e-10, 1e10)
        w = inv / inv.sum(axis=1, keepdims=True)
        expect = (feats[b][:, near] * w[None]).sum(axis=2)
        np.testing.assert_allclose(got[b], expect, rtol=1e-4, atol=1e-5)


def test_three_nn_interpolate_at_a_coarse_point_returns_its_feature():
    coarse = torch.tensor([[[0.0, 1.0, 0.0, 5.0], [0.0, 0.0, 1.0, 5.0], [0.0, 0.0, 0.0, 5.0]]])
    feats = torch.tensor([[[10.0, 20.0, 30.0, 40.0]]])
    got = pointops.three_nn_interpolate(coarse[:, :, 1:2], coarse, feats)
    torch.testing.assert_close(got, torch.tensor([[[20.0]]]))
