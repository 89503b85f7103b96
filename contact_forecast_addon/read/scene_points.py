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
from dataclasses import dataclass, field

import numpy as np

from ..errors import ForecastError
from .mesh_tables import FAR, MeshTable, Placement, build_table, draw_points, exact_triangles, near_blocks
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


def _box_near(corners_local: np.ndarray, matrix: np.ndarray, center: np.ndarray, radius: float) -> bool:
    """Whether the box may reach within `radius` of `center`; a box that is not finite may."""
    pts = corners_local @ matrix[:3, :3].T + matrix[:3, 3]
    if not (np.abs(pts - center) < FAR).all():
        return True
    lo, hi = pts.min(0), pts.max(0)
    gap = np.maximum(lo - center, 0) + np.maximum(center - hi, 0)
    return float(gap @ gap) <= radius * radius


_TABLES: OrderedDict = OrderedDict()      # mesh key -> [MeshTable, the sampling that last used it]
TABLE_BUDGET = 1 << 30                  # bytes of tables kept between forecasts
TABLE_IDLE = 8                          # samplings a table is kept unused (a file closed, a mesh deleted)
_SAMPLINGS = [0]


def _table_key(mesh) -> tuple:
    """Which evaluated mesh this is, without reading its vertices: Blender gives an evaluated mesh a new
    session id whenever its geometry is evaluated again (an edit, a modifier change), and keeps it
    while only frames or transforms change (measured on 4.2-5.0); sizes and a few vertices guard the rest."""
    n = len(mesh.vertices)
    probe = tuple(tuple(mesh.vertices[i].co) for i in range(0, n, max(1, n // 7))) if n else ()
    return mesh.as_pointer(), mesh.session_uid, n, len(mesh.loop_triangles), probe


def mesh_table(mesh) -> MeshTable:
    """The area table of an evaluated mesh, built on first use and kept while the mesh is unchanged."""
    key = _table_key(mesh)
    entry = _TABLES.get(key)
    if entry is None:
        co = np.empty(len(mesh.vertices) * 3, np.float32)
        mesh.vertices.foreach_get("co", co)
        idx = np.empty(len(mesh.loop_triangles) * 3, np.int32)
        mesh.loop_triangles.foreach_get("vertices", idx)
        entry = _TABLES[key] = [build_table(co.reshape(-1, 3), idx.reshape(-1, 3)), 0]
        del co, idx
    entry[1] = _SAMPLINGS[0]
    _TABLES.move_to_end(key)
    return entry[0]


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
    _SAMPLINGS[0] += 1
    depsgraph = context.evaluated_depsgraph_get()
    view_layer = context.view_layer
    own = character_objects(armature)
    include = _collection_objects(include_collection) if include_collection is not None else None
    exclude = _collection_objects(exclude_collection)
    center = np.asarray(center, np.float64)
    rng = np.random.default_rng(seed)
    sampler = SphereSurfaceSampler(np.zeros(3), radius, count, rng)      # about `center`
    drawn_places, drawn_blocks = [], []
    used, excluded, bad, candidates = set(), set(), set(), 0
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
        matrix = np.array(inst.matrix_world, np.float64)
        corners = np.array([tuple(c) for c in ob.bound_box], np.float64)
        if not _box_near(corners, matrix, center, radius):
            continue
        mesh = ob.data
        if mesh is None or len(mesh.polygons) == 0:
            continue
        table = mesh_table(mesh)
        if table.bad:
            bad.add(source.name)
        if abs(np.linalg.det(matrix[:3, :3])) < 1e-30:
            continue                    # scaled flat to nothing: no area
        place = Placement(table, matrix[:3, :3], matrix[:3, 3] - center,  # float64 before any float32
                          owner.name if inst.is_instance else source.name)
        drawn, exact = near_blocks(place, radius)
        if len(exact):
            before = sampler.area
            sampler.add_corners(*exact_triangles(place, exact))
            if sampler.area > before:
                used.add(place.name)
        if len(drawn):
            drawn_places.append(place)
            drawn_blocks.append(drawn)
    if drawn_places:
        points, area, came_from = draw_points(drawn_places, drawn_blocks, radius, count, rng)
        sampler.add_points(points, area)
        used.update(drawn_places[i].name for i in came_from)
    _drop_idle_tables()
    return SceneSample(points=sampler.points().astype(np.float64) + center, objects=sorted(used), area=sampler.area,
                       candidates=candidates, seconds=time.perf_counter() - t0, excluded=sorted(excluded),
                       bad_vertices=sorted(bad))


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
