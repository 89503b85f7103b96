"""Studio rigs in the real bpy module: CMU BVH files imported with Blender's own BVH importer, and a
Unity-named rig whose rest runs every limb straight up, are recognised by what their bone names
mean, say which family they are, and forecast with the keyed rig following the prediction."""
from __future__ import annotations

import numpy as np
import pytest
import studio_rigs

import blender_scenes as bs

# (clip, the family its names are found as, metres per file unit)
CMU_BVH = [("05_06", "CMU BVH, MotionBuilder names", studio_rigs.CMU_UNIT),
           ("16_01", "CMU / Acclaim ASF names", studio_rigs.CMU_UNIT),
           ("131_01", "CMU BVH, 3ds Max names", studio_rigs.CMU_UNIT),
           ("08_01", "Daz / Poser names", 0.01)]          # no toe bones: the feet's tails (End Sites)
# pelvis → neck: on these rigs spine1-3 are interpolated along the spine chain
PRIMARY = [("pelvis", "neck"), ("left_hip", "left_knee"), ("left_knee", "left_ankle"), ("right_hip", "right_knee"),
           ("right_knee", "right_ankle"), ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
           ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"), ("neck", "head")]


def _angle(a, b):
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b)))


def assert_keyed_rig_follows(blender, obj, result):
    """The rig's joints (read through its own joint map) at every keyed frame: bones within 3° of the
    predicted directions, the root within 1 cm."""
    bpy, api = blender.bpy, blender.api
    jmap = api.resolve_joint_map(obj)
    from addon_source import addon_module

    sk = addon_module("rig.joint_maps").SMPLX22
    past = blender.submodule("contact_forecast_addon.read.past")
    rig = past.rig_arrays(obj)
    worst = root = 0.0
    for k, frame in enumerate(result.frames[::7]):
        bpy.context.scene.frame_set(int(frame))
        mw = np.array(obj.matrix_world)
        pose = rig.extend_pose(past.matrices(obj.pose.bones, "matrix", len(obj.pose.bones)))   # with leaf tails
        heads = pose[:, :3, 3] @ mw[:3, :3].T + mw[:3, 3]
        got, want = jmap.joints_from_heads(heads), result.joints[7 * k]
        for p, c in PRIMARY:
            a = _angle(got[sk.index(c)] - got[sk.index(p)], want[sk.index(c)] - want[sk.index(p)])
            worst = max(worst, a)
        root = max(root, np.linalg.norm(got[0] - want[0]))
    assert worst < 3.0
    assert root < 0.01


@pytest.mark.parametrize("clip, family, scale", CMU_BVH)
def test_a_cmu_bvh_from_blenders_importer_is_recognised_and_forecasts(blender, blender_scene, weights, tmp_path,
                                                                       clip, family, scale):
    bpy, api = blender.bpy, blender.api
    obj = studio_rigs.import_cmu_bvh(bpy, clip, tmp_path, scale)
    bs.add_floor(bpy)
    bpy.context.scene.render.fps = 120                   # the CMU capture rate
    bpy.context.scene.frame_set(300)

    usable, line = api.describe_joint_map(obj)
    result = api.forecast(bpy.context, obj, settings=api.ForecastSettings(contact_cleanup=False))

    assert usable and line.startswith(f"{family}: 19 joints mapped, 3 interpolated"), line
    assert result.joint_map == family
    travel = np.linalg.norm(np.ptp(result.past_joints[:, 0], axis=0))
    assert travel > 0.05                                  # the real past was read, not a frozen pose
    assert_keyed_rig_follows(blender, obj, result)


def test_a_unity_rig_whose_rest_runs_along_one_axis_forecasts(blender, blender_scene, weights):
    bpy, api = blender.bpy, blender.api
    bpy.context.scene.render.fps = 30
    obj, names = studio_rigs.build_one_axis_unity_rig(bpy)
    bs.add_floor(bpy)
    rest = {j: np.array(obj.data.bones[n].head_local) for j, n in names.items()}
    assert rest["left_knee"][2] > rest["left_hip"][2]     # the knee above the hip at rest: not a standing rest
    bpy.context.scene.frame_set(60)

    result = api.forecast(bpy.context, obj, settings=api.ForecastSettings(contact_cleanup=False))

    assert result.joint_map == "Unity humanoid names"
    assert np.allclose(result.past_joints[-1, 0], pelvis_at(bpy, obj, names, 60), atol=1e-4)
    assert_keyed_rig_follows(blender, obj, result)


def pelvis_at(bpy, obj, names, frame):
    bpy.context.scene.frame_set(frame)
    return np.array(obj.matrix_world @ obj.pose.bones[names["pelvis"]].head)


def test_a_json_map_of_a_rig_whose_rest_runs_along_one_axis_is_checked_on_its_pose(blender, blender_scene, weights,
                                                                                    tmp_path):
    import json

    bpy, api = blender.bpy, blender.api
    bpy.context.scene.render.fps = 30
    obj, names = studio_rigs.build_one_axis_unity_rig(bpy)
    bs.add_floor(bpy)
    path = tmp_path / "avatar.json"
    path.write_text(json.dumps({"skeleton": "smplx22", "name": "Avatar map", "joints": names}))
    bpy.context.scene.frame_set(60)

    result = api.forecast(bpy.context, obj, settings=api.ForecastSettings(joint_map=str(path), contact_cleanup=False))

    assert result.joint_map == "Avatar map"
    assert_keyed_rig_follows(blender, obj, result)
