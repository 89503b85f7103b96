"""Scene points for the contact network: area-weighted samples on the evaluated triangles of visible
mesh objects (modifiers applied, instances included) within a radius of the character's root,
excluding the character's own meshes (bpy; the sampling math is in sampling.py).

Objects are culled by their bounding boxes before any mesh data is read, so far-away geometry costs
nothing. Each evaluated mesh is read once into an area table (mesh_tables.py), kept while that mesh is
unchanged and shared by its instances and linked duplicates; a forecast then costs what is near the
character: blocks of triangles culled by their boxes, points drawn by area over the rest, and only the
drawn triangles' vertices read. Points are placed relative to the sampling centre in float64, so a shot
100 km from the origin samples as finely as one at it; NaN, infinite or absurdly far vertices (beyond
FAR) are left out with their triangles (an object whose bounding box reaches that far is read, not
culled) and the object is named.
"""
from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass, field, replace

import numpy as np

from ..environment.weights import cpu_threads
from ..errors import ForecastError
from .mesh_tables import (
    FAR,
    MeshTable,
    Placements,
    build_table,
    draw_points,
    exact_triangles,
    near_blocks,
)
from .surface_sampler import SphereSurfaceSampler


@dataclass
class SceneSample:
    points: np.ndarray              # [N, 3] world space, Blender units (float64)
    objects: list                   # names of the objects points came from
    area: float                     # surface area inside the radius (square Blender units)
    candidates: int                 # visible mesh objects or instances considered (before culling)
    seconds: float = 0.0
    excluded: list = field(default_factory=list)   # the character's own objects that were left out
    bad_vertices: list = field(default_factory=list)   # objects with NaN or infinite vertices (left out)
    reused: bool = False            # the points of the sampling before, the scene being unchanged


def character_objects(armature) -> set:
    """The armature's own objects: meshes it deforms, its children (props parented to bones
    included), objects constrained to it, and their children."""
    import bpy

    own = {armature}
    for ob in bpy.data.objects:
        if any(m.type == 'ARMATURE' and m.object == armature for m in getattr(ob, "modifiers", ())):
            own.add(ob)
        elif any(getattr(c, "target", None) == armature for c in ob.constraints):
            own.add(ob)
    for ob in list(own):
        own.update(ob.children_recursive)
    return own


def _collection_objects(collection) -> set:
    return set(collection.all_objects) if collection is not None else set()


def _boxes_near(corners_local: np.ndarray, matrices: np.ndarray, center: np.ndarray, radius: float) -> np.ndarray:
    """Which of the boxes (one local box, matrices [I, 4, 4]) may reach within `radius` of `center`; a
    box that is not finite may."""
    pts = np.einsum("ijk,ck->icj", matrices[:, :3, :3], corners_local) + matrices[:, None, :3, 3]   # [I, 8, 3]
    far = ~(np.abs(pts - center) < FAR).all(axis=(1, 2))
    lo, hi = pts.min(axis=1), pts.max(axis=1)
    gap = np.maximum(lo - center, 0) + np.maximum(center - hi, 0)
    return far | (np.einsum("ij,ij->i", gap, gap) <= radius * radius)


_TABLES: OrderedDict = OrderedDict()      # mesh key -> [MeshTable, the sampling that last used it]
TABLE_BUDGET = 1 << 30                  # bytes of tables kept between forecasts
TABLE_IDLE = 8                          # samplings a table is kept unused (a file closed, a mesh deleted)
_SAMPLINGS = [0]
_SAMPLES: dict = {}                      # armature name -> (stamp, SceneSample): the last sampling of each rig
KEPT_SAMPLES = 8


def _table_key(mesh) -> tuple:
    """Which evaluated mesh this is, without reading its vertices: Blender gives an evaluated mesh a new
    session id whenever its geometry is evaluated again (an edit, a modifier change), and keeps it
    while only frames or transforms change (measured on 4.2-5.0); sizes and a few vertices guard the rest."""
    n = len(mesh.vertices)
    probe = tuple(tuple(mesh.vertices[i].co) for i in range(0, n, max(1, n // 7))) if n else ()
    return mesh.as_pointer(), mesh.session_uid, n, len(mesh.loop_triangles), probe


def mesh_table(mesh, threads: int = 1) -> MeshTable:
    """The area table of an evaluated mesh, built on first use (on up to `threads` threads) and kept
    while the mesh is unchanged."""
    key = _table_key(mesh)
    entry = _TABLES.get(key)
    if entry is None:
        co, faces = mesh_arrays(mesh)
        entry = _TABLES[key] = [build_table(co, faces, threads), 0]
        del co, faces
    entry[1] = _SAMPLINGS[0]
    _TABLES.move_to_end(key)
    return entry[0]


def mesh_arrays(mesh) -> tuple[np.ndarray, np.ndarray]:
    """Vertices [V, 3] and faces of an evaluated mesh: quads [F, 4] where every face has 3 or 4 corners
    (a triangle's last corner twice), read through the mesh's attributes (positions, corner vertices,
    the face of each loop triangle), which are fast to read; else Blender's own loop triangles [F, 3]
    (ten times slower to read: 3 s for 8 M triangles)."""
    co = np.empty(len(mesh.vertices) * 3, np.float32)
    position = mesh.attributes.get("position")
    (position.data if position is not None else mesh.vertices).foreach_get(
        "vector" if position is not None else "co", co)
    co = co.reshape(-1, 3)
    face_of = np.empty(len(mesh.loop_triangles), np.int32)
    mesh.loop_triangle_polygons.foreach_get("value", face_of)
    if _all_quads(face_of, len(mesh.polygons)):
        sides = None
    else:
        sides = np.bincount(face_of, minlength=len(mesh.polygons)) + 2  # a face of k corners: k - 2 triangles
    if sides is None or (len(sides) and sides.max() <= 4):
        corners = np.empty(len(mesh.loops), np.int32)
        corner_vert = mesh.attributes.get(".corner_vert")
        (corner_vert.data if corner_vert is not None else mesh.loops).foreach_get(
            "value" if corner_vert is not None else "vertex_index", corners)
        if sides is None:
            return co, corners.reshape(-1, 4)
        start = np.concatenate([[0], np.cumsum(sides)[:-1]])
        return co, corners[start[:, None] + np.minimum(np.arange(4), sides[:, None] - 1)]
    tris = np.empty(len(mesh.loop_triangles) * 3, np.int32)
    mesh.loop_triangles.foreach_get("vertices", tris)
    return co, tris.reshape(-1, 3)


def _all_quads(face_of: np.ndarray, faces: int) -> bool:
    """Whether the loop triangles' faces [T] are 0, 0, 1, 1, ...: every face split in two, so a quad
    (a subdivided mesh's case; a count of triangles per face costs ten times more on 8 M of them)."""
    if faces == 0 or len(face_of) != 2 * faces:
        return False
    order = np.arange(faces, dtype=np.int32)
    return bool(np.array_equal(face_of[0::2], order) and np.array_equal(face_of[1::2], order))


def _drop_idle_tables() -> None:
    """Tables unused for TABLE_IDLE samplings go, then the least recently used while over budget."""
    for key in [k for k, (_, last) in _TABLES.items() if last < _SAMPLINGS[0] - TABLE_IDLE]:
        del _TABLES[key]
    total = sum(table.nbytes for table, _ in _TABLES.values())
    while len(_TABLES) > 1 and total > TABLE_BUDGET:
        total -= _TABLES.popitem(last=False)[1][0].nbytes


def sample_scene(context, armature, center, radius: float, count: int, seed: int = 0,
                 include_collection=None, exclude_collection=None) -> SceneSample:
    """`count` points within `radius` (Blender units) of `center` (world space).

    include_collection: when given, only its objects are sampled (the character's own included, if put
    there on purpose); exclude_collection: its objects are never sampled.
    """
    from ..blender_data import ownership

    t0 = time.perf_counter()
    depsgraph = context.evaluated_depsgraph_get()
    view_layer = context.view_layer
    threads = cpu_threads(context)                    # Blender's: area tables are built on them
    own = character_objects(armature)
    include = _collection_objects(include_collection) if include_collection is not None else None
    exclude = _collection_objects(exclude_collection)
    center = np.asarray(center, np.float64)
    rng = np.random.default_rng(seed)
    sampler = SphereSurfaceSampler(np.zeros(3), radius, count, rng)      # about `center`
    meshes: dict = {}                   # evaluated mesh pointer -> (mesh, [matrices], [names], [sources])
    excluded, candidates = set(), 0
    for inst in depsgraph.object_instances:
        ob = inst.object
        if ob.type != 'MESH':
            continue
        source = ob.original
        owner = inst.parent.original if inst.is_instance and inst.parent is not None else source
        # An instance is visible with its instancer (its source may sit in a hidden collection);
        # show_self is off for an instancer that does not draw its own geometry.
        if not inst.show_self or not owner.visible_get(view_layer=view_layer):
            continue
        if include is not None:
            if source not in include and owner not in include:
                continue
        elif source in own or owner in own:
            excluded.add(source.name)
            continue
        if source in exclude or owner in exclude:
            continue
        if ownership.is_forecast_part(source) or ownership.is_forecast_part(owner):
            continue                    # a forecast's own preview is not scene
        candidates += 1
        mesh = ob.data
        if mesh is None:
            continue
        entry = meshes.get(mesh.as_pointer())
        if entry is None:
            corners = np.array([tuple(c) for c in ob.bound_box], np.float64)
            entry = meshes[mesh.as_pointer()] = (mesh, corners, [], [], [])
        entry[2].append(np.array(inst.matrix_world, np.float64))
        entry[3].append(owner.name if inst.is_instance else source.name)
        entry[4].append(source.name)
    stamp = _scene_stamp(meshes, center, radius, count, seed, candidates)
    last = _SAMPLES.get(armature.name)
    if last is not None and last[0] == stamp:
        return replace(last[1], points=last[1].points.copy(), seconds=time.perf_counter() - t0, reused=True)
    _SAMPLINGS[0] += 1                  # a table's idle count: samplings that read meshes
    used, bad, groups, pairs = set(), set(), [], []
    for mesh, corners, matrices, names, sources in meshes.values():
        matrices = np.stack(matrices)
        near = _boxes_near(corners, matrices, center, radius)
        near &= np.abs(np.linalg.det(matrices[:, :3, :3])) > 1e-30        # not scaled flat to nothing
        if not near.any() or len(mesh.polygons) == 0:
            continue
        table = mesh_table(mesh, threads)
        if table.bad:
            bad.update(sources[i] for i in np.flatnonzero(near))
        group = Placements(table, matrices[near, :3, :3], matrices[near, :3, 3] - center,   # float64 first
                           [names[i] for i in np.flatnonzero(near)])
        drawn, exact = near_blocks(group, radius)
        if len(exact[0]):
            for i in np.unique(exact[0]):
                before = sampler.area
                sampler.add_corners(*exact_triangles(group, exact[0][exact[0] == i], exact[1][exact[0] == i]))
                if sampler.area > before:
                    used.add(group.names[i])
        if len(drawn[0]):
            groups.append(group)
            pairs.append(drawn)
    if groups:
        points, area, came_from = draw_points(groups, pairs, radius, count, rng)
        sampler.add_points(points, area)
        used.update(came_from)
    _drop_idle_tables()
    sample = SceneSample(points=sampler.points().astype(np.float64) + center, objects=sorted(used),
                         area=sampler.area, candidates=candidates, seconds=time.perf_counter() - t0,
                         excluded=sorted(excluded), bad_vertices=sorted(bad))
    _SAMPLES.pop(armature.name, None)
    _SAMPLES[armature.name] = (stamp, sample)
    while len(_SAMPLES) > KEPT_SAMPLES:
        _SAMPLES.pop(next(iter(_SAMPLES)))
    return sample


def _scene_stamp(meshes: dict, center, radius: float, count: int, seed: int, candidates: int) -> tuple:
    """What a sampling depends on, read without a vertex: each evaluated mesh's identity, session id
    (new whenever its geometry is evaluated again) and sizes, every placement of it, and the sphere.
    Objects a forecast makes are never in `meshes`, so a forecast does not change the stamp."""
    parts = [(tuple(center), float(radius), int(count), int(seed), candidates)]
    for mesh, _corners, matrices, names, _sources in meshes.values():
        parts.append((mesh.as_pointer(), mesh.session_uid, len(mesh.vertices), len(mesh.polygons),
                      np.stack(matrices).tobytes(), tuple(names)))
    return tuple(parts)


def require_scene(sample: SceneSample, armature, scene) -> None:
    """Nothing at all to sample (no visible mesh but the character's) is a bad input."""
    if sample.candidates == 0:
        raise ForecastError(
            f"Scene {scene.name!r} has no visible mesh other than the character {armature.name!r}'s own: "
            f"add a floor or the set around it (or choose an Include collection), so contacts can be forecast")


def sample_warnings(sample: SceneSample) -> list[str]:
    """What the user should know about the scene the points came from."""
    if not sample.bad_vertices:
        return []
    names = ", ".join(repr(n) for n in sample.bad_vertices)
    verb = "has" if len(sample.bad_vertices) == 1 else "have"
    return [f"{names} {verb} NaN, infinite or absurdly large vertex coordinates: those triangles were left "
            f"out of the scene points"]
