"""Scene points from bad or far-away geometry, in the real bpy module: a floor with NaN or infinite
vertices is still sampled by its finite triangles and named in a warning; a shot far from the origin
forecasts as it does at the origin.

Before: a floor with a NaN vertex, or one Blender stores as FLT_MAX (what it makes of inf), was used
with no word about it (where the bounding box itself was not finite, the floor was culled: 0 points); the
same shot moved by 10 km forecast 1.3 mm away from itself at the origin, since world coordinates were
float32 before the root was subtracted."""
from __future__ import annotations

import numpy as np
import pytest

import blender_scenes as bs


@pytest.mark.parametrize("bad", [(14.0, 0.0, float("inf")), (float("nan"),) * 3], ids=["infinite", "nan"])
def test_a_floor_with_a_bad_vertex_is_sampled_by_its_finite_triangles(blender, blender_scene, weights, bad):
    bpy, api = blender.bpy, blender.api
    scene = bpy.context.scene
    scene.render.fps, scene.frame_end = 30, 200
    rig = bs.build_rig(bpy)
    bs.key_walk(bpy, rig)
    floor = bs.add_floor(bpy, subdivisions=8)
    floor.data.vertices[0].co = bad
    scene.frame_set(60)

    result = api.forecast(bpy.context, rig)

    assert len(result.scene_points) == 256 and np.isfinite(result.scene_points).all()
    assert np.abs(result.scene_points[:, 2]).max() < 1e-5          # all on the floor
    assert any("'Floor' has NaN, infinite or absurdly large vertex coordinates" in w for w in result.warnings)


def _forecast_at(blender, offset):
    bpy, api = blender.bpy, blender.api
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    scene = bpy.context.scene
    scene.render.fps, scene.frame_end = 30, 200
    rig = bs.build_rig(bpy)
    bs.key_walk(bpy, rig)
    floor = bs.add_floor(bpy)
    rig.location = floor.location = offset
    scene.frame_set(60)
    return api.forecast(bpy.context, rig, settings=api.ForecastSettings(contact_cleanup=False))


def test_a_shot_far_from_the_origin_forecasts_as_it_does_at_the_origin(blender, blender_scene, weights):
    at_origin = _forecast_at(blender, (0.0, 0.0, 0.0))
    for km, tolerance in ((10, 0.001), (100, 0.008), (1000, 0.06)):
        offset = np.array([km * 1000.0, -km * 700.0, 0.0])
        far = _forecast_at(blender, tuple(offset))
        assert np.isfinite(far.joints).all()
        assert np.abs(far.joints - offset - at_origin.joints).max() <= tolerance, km
