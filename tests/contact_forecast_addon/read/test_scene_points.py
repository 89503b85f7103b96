"""Scene sampling on the installed add-on: surfaces, radius, the character left out, instances, scale."""
from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

import blender_scenes as bs


def sample(blender, rig, center, radius=2.5, count=2000, **kw):
    ss = blender.submodule("contact_forecast_addon.read.scene_points")
    return ss.sample_scene(blender.bpy.context, rig, np.asarray(center, float), radius, count, **kw)


def skinned_body(bpy, rig):
    """A mesh the rig deforms (its body) and a prop parented to a bone (in its hand)."""
    body = bs.add_box(bpy, "Body", (0, 0, 1.0), (0.4, 0.3, 1.6))
    mod = body.modifiers.new("Armature", 'ARMATURE')
    mod.object = rig
    prop = bs.add_box(bpy, "Sword", (0.7, 0, 1.4), (0.05, 0.05, 0.8))
    prop.parent = rig
    prop.parent_type, prop.parent_bone = 'BONE', "left_wrist"
    return body, prop


def test_points_lie_on_the_surfaces_within_the_radius_and_never_on_the_character(blender, blender_scene):
    bpy = blender.bpy
    rig = bs.build_rig(bpy)
    skinned_body(bpy, rig)
    bs.add_floor(bpy, size=40)                       # two huge triangles: sampled in their disc
    bs.add_box(bpy, "Table", (1.2, 0.0, 0.375), (1.0, 0.6, 0.75))
    centre = np.array([0.0, 0.0, 0.95])

    s = sample(blender, rig, centre, count=4000)

    pts = s.points
    assert pts.shape == (4000, 3) and pts.dtype == np.float64          # world: exact far from the origin
    assert np.linalg.norm(pts - centre, axis=1).max() <= 2.5 + 1e-5
    on_floor = np.abs(pts[:, 2]) < 1e-5
    table = (np.abs(pts[:, 0] - 1.2) <= 0.5 + 1e-5) & (np.abs(pts[:, 1]) <= 0.3 + 1e-5) & (pts[:, 2] <= 0.75 + 1e-5)
    on_table_surface = table & ((np.abs(pts[:, 2] - 0.75) < 1e-5) | (np.abs(np.abs(pts[:, 0] - 1.2) - 0.5) < 1e-5)
                                | (np.abs(np.abs(pts[:, 1]) - 0.3) < 1e-5) | on_floor)
    assert (on_floor | on_table_surface).all()
    assert sorted(s.objects) == ["Floor", "Table"] and sorted(s.excluded) == ["Body", "Sword"]
    # area-weighted: the floor disc (~π·(2.5² - 0.95²)) against the table's ~2.7 m² in the sphere
    floor_area = np.pi * (2.5 ** 2 - 0.95 ** 2)
    assert s.area == pytest.approx(floor_area + 2.7, rel=0.15)
    share = on_floor.mean()
    assert share == pytest.approx(1 - 2.7 / s.area + 0.6 * 0.9 / s.area, abs=0.08)


def test_modifiers_and_instances_are_sampled_where_they_are_evaluated(blender, blender_scene):
    bpy = blender.bpy
    rig = bs.build_rig(bpy)
    # an array modifier puts copies of a step where the mesh itself has none
    step = bs.add_box(bpy, "Step", (1.0, -1.0, 0.1), (0.3, 0.3, 0.2))
    arr = step.modifiers.new("Array", 'ARRAY')
    arr.count, arr.relative_offset_displace = 3, (0, 1.5, 0)
    # a collection instance of a wall hidden from the view layer, shown through its instancer
    walls = bpy.data.collections.new("Walls")
    bs.add_box(bpy, "Wall", (0, 0, 1.0), (2.0, 0.1, 2.0), collection=walls)
    bpy.context.scene.collection.children.link(walls)
    bpy.context.view_layer.layer_collection.children["Walls"].exclude = True
    inst = bpy.data.objects.new("WallInstance", None)
    inst.instance_type, inst.instance_collection = 'COLLECTION', walls
    inst.location = (0, 1.5, 0)
    bpy.context.scene.collection.objects.link(inst)
    # a hidden object is not sampled
    hidden = bs.add_box(bpy, "Hidden", (-1.0, 0.0, 0.5), (0.5, 0.5, 0.5))
    hidden.hide_set(True)

    s = sample(blender, rig, (0.0, 0.0, 0.95), count=3000)

    assert sorted(s.objects) == ["Step", "WallInstance"]
    assert (s.points[:, 1] > 0.5).any()                  # the wall instance at y = 1.5 ± 0.05
    assert (np.abs(s.points[:, 1] - 1.5) < 0.05 + 1e-5).sum() > 100
    copies = np.round((s.points[s.points[:, 1] < 1.0, 1] + 1.0) / 0.45)   # array copies at -1.0, -0.55, -0.1
    assert set(copies.astype(int)) == {0, 1, 2}
    assert not ((np.abs(s.points[:, 0] + 1.0) < 0.25 + 1e-5) & (np.abs(s.points[:, 1]) < 0.25)).any()


def test_include_and_exclude_collections_override_the_choice(blender, blender_scene):
    bpy = blender.bpy
    rig = bs.build_rig(bpy)
    body, _ = skinned_body(bpy, rig)
    props = bpy.data.collections.new("Props")
    bpy.context.scene.collection.children.link(props)
    crate = bs.add_box(bpy, "Crate", (0.8, 0.0, 0.25), (0.5, 0.5, 0.5), collection=props)
    bs.add_floor(bpy)
    only = bpy.data.collections.new("OnlyThese")
    bpy.context.scene.collection.children.link(only)
    only.objects.link(crate)
    only.objects.link(body)                    # put there on purpose: sampled although it is the character's

    assert "Crate" not in sample(blender, rig, (0, 0, 0.95), exclude_collection=props).objects
    assert sorted(sample(blender, rig, (0, 0, 0.95), include_collection=only).objects) == ["Body", "Crate"]


def test_non_uniform_object_scale_is_sampled_by_world_area(blender, blender_scene):
    bpy = blender.bpy
    rig = bs.build_rig(bpy)
    a = bs.add_floor(bpy, size=1.0, name="Stretched")
    a.location, a.scale = (-0.8, 0, 0), (1.0, 3.0, 1.0)          # 3 m² in world space
    b = bs.add_floor(bpy, size=1.0, name="Plain")
    b.location = (0.8, 0, 0)                                      # 1 m²
    s = sample(blender, rig, (0, 0, 0), radius=10.0, count=20000)
    assert s.area == pytest.approx(4.0, rel=0.02)
    assert (s.points[:, 0] < 0).mean() == pytest.approx(0.75, abs=0.02)


def test_millions_of_triangles_stay_bounded_in_memory(blender, blender_scene):
    bpy = blender.bpy
    rig = bs.build_rig(bpy)
    near = bs.add_floor(bpy, size=6.0, name="NearTerrain", subdivisions=400)     # 320k triangles, near
    far = bs.add_floor(bpy, size=6.0, name="FarTerrain", subdivisions=400)       # culled by its box
    far.location = (50.0, 0, 0)
    sub = near.modifiers.new("Subdiv", 'SUBSURF')
    sub.levels, sub.subdivision_type = 1, "SIMPLE"                              # 1.3M evaluated triangles
    depsgraph = bpy.context.evaluated_depsgraph_get()
    tris = len(near.evaluated_get(depsgraph).data.loop_triangles)
    assert tris > 1_000_000
    sample(blender, rig, (0, 0, 0.95), count=100)                                # evaluate once

    s = sample(blender, rig, (0, 0, 0.95), count=5000)      # (its speed is what `make bench` measures)
    tracemalloc.start()
    sample(blender, rig, (0, 0, 0.95), count=5000)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    assert s.points.shape == (5000, 3) and s.objects == ["NearTerrain"]
    # bounded by one mesh's arrays and a chunk of triangles, not by the scene (float32 xyz of
    # 1.3M triangles' corners alone would be 46 MB)
    assert peak < 200e6


def test_an_empty_neighbourhood_gives_no_points(blender, blender_scene):
    bpy = blender.bpy
    rig = bs.build_rig(bpy)
    far = bs.add_floor(bpy, size=2.0)
    far.location = (30, 0, 0)
    s = sample(blender, rig, (0, 0, 0.95))
    assert s.points.shape == (0, 3) and s.candidates == 1 and s.objects == []


def test_fine_and_coarse_meshes_get_points_by_their_area(blender, blender_scene):
    bpy = blender.bpy
    rig = bs.build_rig(bpy)
    fine = bs.add_floor(bpy, size=1.0, name="Fine", subdivisions=80)          # 13,122 triangles
    fine.location = (-0.6, 0.0, 0.0)
    coarse = bs.add_floor(bpy, size=1.0, name="Coarse")                        # 2 triangles
    coarse.location = (0.6, 0.0, 0.0)
    s = sample(blender, rig, (0.0, 0.0, 0.5), count=8000)
    assert sorted(s.objects) == ["Coarse", "Fine"] and s.area == pytest.approx(2.0, rel=1e-4)
    share = np.mean(s.points[:, 0] < 0)
    assert share == pytest.approx(0.5, abs=3 * np.sqrt(0.25 / 8000) + 0.005)


def test_an_edited_mesh_is_sampled_as_it_is_now(blender, blender_scene):
    bpy = blender.bpy
    rig = bs.build_rig(bpy)
    floor = bs.add_floor(bpy, size=4.0, subdivisions=40)
    assert np.allclose(sample(blender, rig, (0, 0, 0.5)).points[:, 2], 0.0, atol=1e-6)
    co = np.empty(3 * len(floor.data.vertices), np.float32)
    floor.data.vertices.foreach_get("co", co)
    co[2::3] += 0.3
    floor.data.vertices.foreach_set("co", co)
    floor.data.update()
    assert np.allclose(sample(blender, rig, (0, 0, 0.5)).points[:, 2], 0.3, atol=1e-6)
    floor.data.vertices[0].co.z = 0.25                   # one vertex, the corner far outside the sphere
    floor.data.update()
    assert np.allclose(sample(blender, rig, (0, 0, 0.5)).points[:, 2], 0.3, atol=1e-6)
    wave = floor.modifiers.new("Displace", 'DISPLACE')
    wave.strength, wave.mid_level = 0.2, 0.0                              # no texture: all moved up by 0.2
    assert np.allclose(sample(blender, rig, (0, 0, 0.5)).points[:, 2], 0.5, atol=1e-5)


def test_linked_duplicates_are_sampled_where_each_one_is(blender, blender_scene):
    bpy = blender.bpy
    rig = bs.build_rig(bpy)
    first = bs.add_box(bpy, "Crate", (0.0, 0.0, 0.0), (0.2, 0.2, 0.2))
    for i in range(1, 12):
        copy = first.copy()                              # shares the mesh, as Alt+D does
        copy.location = (np.cos(i) * 1.5, np.sin(i) * 1.5, 0.5)
        bpy.context.scene.collection.objects.link(copy)
    s = sample(blender, rig, (0, 0, 0.5), count=6000)
    assert len(s.objects) == 12 and s.area == pytest.approx(12 * 0.24, rel=0.01)
    for ob in bpy.data.objects:
        if ob.type == 'MESH' and ob.data == first.data:
            near = np.abs(s.points - np.array(ob.location)).max(axis=1) <= 0.1 + 1e-5
            assert near.sum() > 300, ob.name


def test_triangles_read_fast_are_blenders_own(blender, blender_scene):
    """Faces of 3 and 4 corners are read as quads from the mesh's corner vertices (fast to read); the
    triangles they count as are the loop triangles Blender makes, concave quads included; a face of 5
    corners takes Blender's own."""
    bpy = blender.bpy
    ss = blender.submodule("contact_forecast_addon.read.scene_points")
    tables = blender.submodule("contact_forecast_addon.read.mesh_tables")
    verts = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0),           # a square
             (2, 0, 0), (3, 0, 0), (2.3, 0.3, 0), (2, 1, 0),       # concave at corner 2
             (4, 0, 0), (4.7, 0.7, 0), (5, 0, 0), (5, 1, 0),       # concave at corner 1
             (6, 0, 0), (7, 0, 0), (6.5, 1, 0),                    # a triangle
             (8, 0, 0), (9, 0, 0), (9, 1, 0), (8.5, 1.5, 0), (8, 1, 0)]   # a pentagon
    faces = [(0, 1, 2, 3), (4, 5, 6, 7), (8, 9, 10, 11), (12, 13, 14)]
    for kind in ("quads", "mixed", "pentagon"):
        with_pentagon = kind == "pentagon"
        mesh = bpy.data.meshes.new("Mixed")
        mesh.from_pydata(verts, [], faces[:3] if kind == "quads" else
                         faces + ([(15, 16, 17, 18, 19)] if with_pentagon else []))
        mesh.calc_loop_triangles()
        own = np.empty(3 * len(mesh.loop_triangles), np.int32)
        mesh.loop_triangles.foreach_get("vertices", own)
        table = tables.build_table(*ss.mesh_arrays(mesh))
        assert table.faces.shape == ((10, 3) if with_pentagon else (3 if kind == "quads" else 4, 4))
        tris = tables.face_triangles(table, np.arange(len(table.faces))).reshape(-1, 3)
        tris = [t for t in tris.tolist() if len(set(t)) == 3]          # a triangle's second is no triangle
        assert sorted(map(sorted, tris)) == sorted(map(sorted, own.reshape(-1, 3).tolist()))
