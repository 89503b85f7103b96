"""What the contact network's point branch computes from the coordinates alone, for one sample: each
level's centres (furthest point sampling) and neighbours (ball query), each PVConv's voxels and
trilinear corners, each feature propagation's three nearest neighbours.

Each is computed once, when a block first asks for it: the second set abstraction's 8^3 grid is also the
first feature propagation's, and a PVConv's trilinear corners are found once for its grid.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import pointops


class VoxelGrid(NamedTuple):
    """A level's points in one PVConv's voxel grid."""
    layout: pointops.VoxelLayout          # which voxel each point falls in
    corners: tuple                        # `pointops.trilinear_corners`: where each point reads the grid back


class Geometry:
    """The coordinate work of `ContactNet.one` on points [N, 3]; `net` gives the blocks (`sa`).

    Keys: ("voxels", level, resolution) -> VoxelGrid; ("group", i) -> (the centres [M, 3] of set
    abstraction i, which are level i + 1; their neighbours' indices [M, K]); ("nn", level) -> the three
    nearest points of level + 1 for each point of `level` (`pointops.three_nn`).
    """

    def __init__(self, net, points: np.ndarray):
        self.net = net
        self.levels = [points]
        self.results: dict = {}

    def get(self, *key):
        if key not in self.results:
            self.results[key] = self._run(*key)
        return self.results[key]

    def _run(self, kind: str, level: int, resolution: int = 0):
        coords = self.levels[level]
        if kind == "voxels":
            u = pointops.normalize_coords(coords, resolution)
            return VoxelGrid(pointops.voxel_layout(u, resolution), pointops.trilinear_corners(u, resolution))
        if kind == "group":
            sa = self.net.sa[level]
            centers = coords[pointops.furthest_point_sample(coords, sa.num_centers)]
            self.levels.append(centers)
            return centers, pointops.ball_query(centers, coords, sa.radius, sa.num_neighbors)
        return pointops.three_nn(coords, self.levels[level + 1])
