"""Area tables for large scenes (read/mesh_tables.py, numpy only, no bpy): culled blocks, drawn points
uniform per world area, large triangles sent to the exact path."""
from __future__ import annotations

import numpy as np
import pytest

from addon_source import addon_module

tables = addon_module("read.mesh_tables")


def grid(size: float, cuts: int, x: float = 0.0, z: float = 0.0):
    """A square floor of cuts x cuts quads (two triangles each) centred at (x, 0, z)."""
    xs = np.linspace(-size / 2, size / 2, cuts + 1)
    gx, gy = np.meshgrid(xs + x, xs)
    verts = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)], axis=1)
    n = cuts + 1
    r, c = np.divmod(np.arange(cuts * cuts), cuts)
    a, b, d, e = r * n + c, r * n + c + 1, (r + 1) * n + c + 1, (r + 1) * n + c
    tris = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, e], 1)])
    return verts, tris


def place(table, linear=np.eye(3), offset=(0.0, 0.0, 0.0), name="mesh"):
    """One instance of `table`."""
    return tables.Placements(table, np.asarray(linear, float)[None], np.asarray(offset, float)[None], [name])


def draw(groups, radius, count=8000, seed=0):
    drawn, exact = zip(*(tables.near_blocks(g, radius) for g in groups))
    assert all(len(e[0]) == 0 for e in exact)
    return tables.draw_points(list(groups), list(drawn), radius, count, np.random.default_rng(seed))


def test_fine_and_coarse_triangles_get_the_same_density_per_area():
    fine = place(tables.build_table(*grid(1.0, 60, x=-0.6)), name="fine")        # 7,200 triangles
    coarse = place(tables.build_table(*grid(1.0, 1, x=0.6)), name="coarse")      # 2 triangles
    points, area, used = draw([fine, coarse], radius=10.0)
    assert area == pytest.approx(2.0, rel=1e-6)                   # both inside: every draw kept
    assert used == {"fine", "coarse"}
    share = np.mean(points[:, 0] < 0)
    assert share == pytest.approx(0.5, abs=3 * np.sqrt(0.25 / len(points)) + 0.005)
    # uniform within each square too: a quarter of each square's points in each quadrant
    left = points[points[:, 0] < 0]
    assert np.mean((left[:, 0] < -0.6) & (left[:, 1] < 0)) == pytest.approx(0.25, abs=0.03)


def quads(size: float, cuts: int):
    """The grid's faces as quads and a triangle written as a quad with its last corner twice."""
    verts, tris = grid(size, cuts)
    half = len(tris) // 2
    faces = np.concatenate([tris[:half], tris[half:, 2:]], axis=1)[:, [0, 1, 2, 3]]   # a, b, d, e
    verts = verts.copy()
    faces = np.concatenate([faces, [[0, 1, cuts + 2, cuts + 2]]])
    return verts, faces


def test_quads_count_as_their_two_triangles_a_concave_one_split_inside():
    verts, faces = quads(2.0, 40)
    dent = faces[5]
    verts[dent[1]] = 0.1 * verts[dent[1]] + 0.9 * (verts[dent[0]] + verts[dent[2]] + verts[dent[3]]) / 3
    table = tables.build_table(verts, faces)
    assert table.faces.shape[1] == 4 and table.split[5] and table.split.sum() == 1
    tri = tables.face_triangles(table, np.arange(len(faces))).reshape(-1, 3)
    v = verts[tri]
    areas = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    assert table.cum_area[-1] == pytest.approx(areas.sum(), rel=1e-6)
    p = verts[dent].astype(float)
    inside = _tri(p[1], p[2], p[3]) + _tri(p[1], p[3], p[0])          # split along 1-3, at the dent
    assert table.cum_area[5] - table.cum_area[4] == pytest.approx(inside, rel=1e-5)
    assert inside < _tri(p[0], p[1], p[2]) + _tri(p[0], p[2], p[3])     # the other split reaches outside
    points, area, _ = draw([place(table)], radius=10.0, count=20000)
    assert area == pytest.approx(table.cum_area[-1], rel=1e-6)
    # uniform: a quarter of the points in each quadrant
    assert np.mean((points[:, 0] < 0) & (points[:, 1] < 0)) == pytest.approx(0.25, abs=0.015)


def _tri(a, b, c):
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a))


def test_only_the_blocks_near_the_sphere_are_drawn_and_the_area_is_what_it_cuts():
    table = tables.build_table(*grid(10.0, 300))                  # 180,000 triangles, 44 blocks
    drawn, exact = tables.near_blocks(place(table), 1.0)
    assert len(exact[0]) == 0 and 0 < len(drawn[0]) < len(table.block_area) / 3
    points, area, _ = draw([place(table)], radius=1.0)
    assert len(points) == 8000
    assert np.linalg.norm(points, axis=1).max() <= 1.0 + 1e-9
    assert area == pytest.approx(np.pi, rel=0.03)
    # uniform over the disc: half the points within radius 1/sqrt(2)
    assert np.mean(np.linalg.norm(points, axis=1) < 2 ** -0.5) == pytest.approx(0.5, abs=0.03)


def test_a_non_uniform_scale_is_drawn_by_world_area():
    table = tables.build_table(*grid(1.0, 20))
    tilted = np.array([[1.0, 0.0, 0.0], [0.0, 0.6, -0.8], [0.0, 0.8, 0.6]]) @ np.diag([1.0, 1.0, 2.0])
    both = tables.Placements(table, np.stack([np.diag([1.0, 3.0, 1.0]), tilted]),    # 3 m², and 1 m²:
                             np.array([(-0.8, 0, 0), (0.8, 0, 0)]), ["stretched", "plain"])  # scaled off its plane
    points, area, _ = draw([both], radius=10.0, count=20000)
    assert area == pytest.approx(4.0, rel=0.03)
    assert np.mean(points[:, 0] < 0) == pytest.approx(0.75, abs=0.015)


def test_a_mirrored_and_rotated_instance_lands_where_its_matrix_puts_it():
    table = tables.build_table(*grid(1.0, 10))
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([-2.0, 2.0, 2.0])
    points, area, _ = draw([place(table, turn, (0.0, 0.0, 0.5))], radius=10.0)
    assert area == pytest.approx(4.0, rel=1e-6)
    assert np.allclose(points[:, 2], 0.5) and np.abs(points[:, :2]).max() <= 1.0 + 1e-9


def test_triangles_as_large_as_the_sphere_go_to_the_exact_path():
    table = tables.build_table(*grid(1000.0, 1))
    drawn, exact = tables.near_blocks(place(table), 1.0)
    assert len(drawn[0]) == 0 and list(exact[1]) == [0]
    v0, v1, v2 = tables.exact_triangles(place(table, offset=(0, 0, -0.25)), *exact)
    assert v0.shape == (2, 3) and np.allclose(v0[:, 2], -0.25)


def test_far_blocks_give_nothing_and_bad_vertices_are_left_out():
    verts, tris = grid(1.0, 4)
    verts[3] = np.nan
    verts[7] = (3.4e38, 0.0, 0.0)                                  # Blender's inf
    table = tables.build_table(verts, tris)
    assert table.bad and len(table.faces) < len(tris)
    assert np.isfinite(table.cum_area).all()
    drawn, exact = tables.near_blocks(place(table, offset=(50.0, 0, 0)), 1.0)
    assert len(drawn[0]) == 0 and len(exact[0]) == 0


def test_a_table_built_on_threads_slice_by_slice_is_the_one_built_at_once(monkeypatch):
    verts, faces = quads(4.0, 120)                                   # 14,401 faces, a concave one among them
    verts[faces[7, 1]] = 0.1 * verts[faces[7, 1]] + 0.9 * verts[faces[7, [0, 2, 3]]].mean(axis=0)
    whole = tables.build_table(verts, faces)
    monkeypatch.setattr(tables, "SLICE", 2 * tables.BLOCK)             # 2 blocks a slice: 2 slices per thread
    for threads in (1, 3):
        sliced = tables.build_table(verts, faces, threads=threads)
        for name in ("faces", "split", "cum_area", "block_lo", "block_hi", "block_area", "block_width"):
            assert np.array_equal(getattr(sliced, name), getattr(whole, name)), name
    assert whole.split[7] and len(whole.block_area) == 4
