"""The demo character's body, of our own making: one smooth tapered capsule per bone (the torso's
wider than deep, the head a rounded egg), each part rigidly owned by its bone. numpy only.

`mannequin_mesh_arrays(heads, tails, names, lateral)` gives the vertices, faces and the owning bone of
every vertex; the demo skins it to the rig with one vertex group per bone.
"""
from __future__ import annotations

import numpy as np

# Per bone (by joint name, or its side-less suffix): radius at the head end and at the tail end (m),
# the cross-section's width and depth factors (torso: wide across, shallow front to back), and where
# along the bone (0 = head joint, 1 = tail) the two end spheres are centred.
SHAPES = {
    "pelvis": (0.115, 0.105, 1.45, 0.85, 0.0, 1.0),
    "spine1": (0.105, 0.105, 1.35, 0.8, 0.0, 1.0),
    "spine2": (0.11, 0.12, 1.35, 0.8, 0.0, 1.0),
    "spine3": (0.125, 0.075, 1.4, 0.8, 0.0, 0.9),
    "neck": (0.05, 0.048, 1.0, 1.0, 0.0, 1.0),
    "head": (0.092, 0.088, 0.9, 1.05, 0.3, 0.5),
    "collar": (0.05, 0.05, 1.0, 1.0, 0.1, 1.0),
    "hip": (0.08, 0.058, 1.0, 1.0, 0.0, 1.0),
    "knee": (0.055, 0.042, 1.0, 1.0, 0.0, 1.0),
    "ankle": (0.042, 0.034, 1.0, 1.0, 0.0, 1.0),
    "foot": (0.034, 0.028, 1.0, 1.0, 0.0, 0.8),
    "shoulder": (0.047, 0.04, 1.0, 1.0, 0.0, 1.0),
    "elbow": (0.04, 0.032, 1.0, 1.0, 0.0, 1.0),
    "wrist": (0.034, 0.028, 1.0, 1.0, 0.0, 0.7),
}


def part_shape(name: str) -> tuple:
    """The SHAPES entry of a joint name (left_knee → knee)."""
    return SHAPES.get(name) or SHAPES[name.split("_", 1)[-1]]


def capsule_arrays(a: np.ndarray, b: np.ndarray, ra: float, rb: float, across: np.ndarray,
                   width: float = 1.0, depth: float = 1.0, rings: int = 5, sides: int = 12):
    """A tapered capsule from sphere centre `a` (radius ra) to `b` (rb), metres; `across` [3] the
    direction scaled by `width` (the one normal to it and the axis by `depth`). Returns vertices
    [2 + 2·rings·sides, 3] and faces (vertex index lists, outward): a pole, `rings` latitude rings
    per end, a pole."""
    axis = b - a
    length = np.linalg.norm(axis)
    axis = axis / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])
    u = across - axis * (across @ axis)
    if np.linalg.norm(u) < 1e-6:
        u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u = u / np.linalg.norm(u)
    v = np.cross(axis, u)
    ang = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    ring = width * np.cos(ang)[:, None] * u + depth * np.sin(ang)[:, None] * v      # [S, 3]
    lat = np.linspace(0, np.pi / 2, rings + 1)[1:]            # from the pole to the equator
    verts = [a - ra * axis]
    for t in lat:                                             # head half: pole → equator
        verts += list(a - ra * np.cos(t) * axis + ra * np.sin(t) * ring)
    for t in lat[::-1]:                                       # tail half: equator → pole
        verts += list(b + rb * np.cos(t) * axis + rb * np.sin(t) * ring)
    verts.append(b + rb * axis)
    last = 1 + 2 * rings * sides
    faces = [[0, 1 + (k + 1) % sides, 1 + k] for k in range(sides)]
    for r in range(2 * rings - 1):
        lo, hi = 1 + r * sides, 1 + (r + 1) * sides
        faces += [[lo + k, lo + (k + 1) % sides, hi + (k + 1) % sides, hi + k] for k in range(sides)]
    top = 1 + (2 * rings - 1) * sides
    faces += [[top + k, top + (k + 1) % sides, last] for k in range(sides)]
    return np.array(verts), faces


def mannequin_mesh_arrays(heads: np.ndarray, tails: np.ndarray, names, lateral: np.ndarray):
    """The body around bones heads/tails [B, 3] (world metres) named `names` [B]; `lateral` [3] the
    body's left-right direction at rest. Returns (vertices [V, 3], faces as vertex index lists, the
    bone index of each vertex [V])."""
    verts, faces, owner = [], [], []
    for bone, (h, t, name) in enumerate(zip(np.asarray(heads, float), np.asarray(tails, float), names)):
        ra, rb, width, depth, fa, fb = part_shape(name)
        pv, pf = capsule_arrays(h + fa * (t - h), h + fb * (t - h), ra, rb, np.asarray(lateral, float),
                                width, depth)
        base = sum(len(x) for x in verts)
        verts.append(pv)
        faces += [[base + i for i in f] for f in pf]
        owner.append(np.full(len(pv), bone))
    return np.concatenate(verts), faces, np.concatenate(owner)
