"""Area-weighted points on triangles inside a sphere (read/surface_sampler.py, numpy only, no bpy)."""
from __future__ import annotations

import numpy as np

from addon_source import addon_module

sampler_module = addon_module("read.surface_sampler")


def square(size: float, z: float = 0.0, x: float = 0.0):
    """Two triangles of a square (vertices [4, 3], triangles [2, 3]) centred at (x, 0, z)."""
    h = size / 2
    v = np.array([(x - h, -h, z), (x + h, -h, z), (x + h, h, z), (x - h, h, z)])
    return v, np.array([(0, 1, 2), (0, 2, 3)])


def sampler(count=4000, radius=1.0, seed=0):
    return sampler_module.SphereSurfaceSampler(np.zeros(3), radius, count, np.random.default_rng(seed))


def test_a_huge_floor_is_sampled_only_inside_the_sphere_and_by_its_area_there():
    s = sampler()
    s.add_mesh(*square(1000.0))
    points = s.points()
    assert len(points) == 4000
    assert np.linalg.norm(points, axis=1).max() <= 1.0 + 1e-9
    assert np.allclose(points[:, 2], 0.0)
    assert abs(s.area - np.pi) < 0.05                 # the disc the sphere cuts from the floor
    # uniform over the disc: half the points within radius 1/sqrt(2)
    assert abs(np.mean(np.linalg.norm(points, axis=1) < 2 ** -0.5) - 0.5) < 0.03


def test_two_surfaces_share_the_points_by_their_area_inside_the_sphere():
    s = sampler(count=6000)
    s.add_mesh(*square(0.5, z=0.0))                   # 0.25 m²
    s.add_mesh(*square(1.0, z=0.3))                   # cut by the sphere: a disc of radius sqrt(1 - 0.09)
    points = s.points()
    on_small = np.mean(np.abs(points[:, 2]) < 1e-9)
    upper_area = min(1.0, np.pi * (1 - 0.09))
    assert abs(on_small - 0.25 / (0.25 + upper_area)) < 0.03


def test_triangles_far_from_the_sphere_give_nothing():
    s = sampler()
    s.add_mesh(*square(1.0, x=5.0))
    assert s.area == 0.0 and len(s.points()) == 0


def test_the_same_seed_gives_the_same_points():
    a, b = sampler(seed=3), sampler(seed=3)
    for s in (a, b):
        s.add_mesh(*square(3.0))
    assert np.array_equal(a.points(), b.points())
