"""Joint maps (no bpy): presets, detection by normalised names, pose checks, JSON maps, spines."""
from __future__ import annotations

import json

import numpy as np
import pytest

import forecast_rigs
from addon_source import addon_module

jm = addon_module("rig.joint_maps")
RigArrays = addon_module("rig.arrays").RigArrays
ForecastError = addon_module("errors").ForecastError


def rig_named(spec_id, rename=lambda n: n):
    """The test skeleton with its bones named by a preset (a RigDescription)."""
    spec = jm.preset(spec_id)
    heads = forecast_rigs.rest_joints()
    names = [rename(spec.joints.get(j, j)) for j in forecast_rigs.JOINTS]
    return RigArrays.from_heads(names, list(forecast_rigs.PARENTS), heads)


@pytest.mark.parametrize("spec_id", ["smplx", "mixamo", "rigify_metarig", "rigify_generated", "unreal"])
def test_each_preset_is_detected_from_its_bone_names(spec_id):
    spec, found = jm.detect_joint_map(rig_named(spec_id))
    assert spec.id == spec_id
    assert len(found) == 22


@pytest.mark.parametrize("prefix", ["mixamorig:", "mixamorig1:", "mixamorig2:", "mixamorig_", ""])
def test_mixamo_is_detected_with_any_of_its_prefixes(prefix):
    rig = rig_named("mixamo", lambda n: prefix + n)
    spec, found = jm.detect_joint_map(rig)
    assert spec.id == "mixamo" and len(found) == 22
    resolved = jm.bind_joint_map(spec, rig)
    assert resolved.bones["left_hip"] == prefix + "LeftUpLeg"


def test_names_are_matched_case_and_separator_blind():
    assert jm.normalize_bone_name("Upper Arm.L") == jm.normalize_bone_name("upper-arm_l") == "upper_arm_l"
    assert jm.normalize_bone_name("mixamorig7:LeftHand", r"mixamorig\d*[:_]?") == "lefthand"
    rig = rig_named("unreal", str.upper)
    assert jm.detect_joint_map(rig)[0].id == "unreal"


def test_mpfb_rig_maps_with_its_five_spine_bones_interpolated():
    # MPFB: root (pelvis) → spine05 … spine01 → neck01; five spine bones between pelvis and neck
    heads = forecast_rigs.rest_joints()
    spec = jm.preset("mpfb")
    names = [spec.joints.get(j, j) for j in forecast_rigs.JOINTS]
    parents = list(forecast_rigs.PARENTS)
    pelvis_z, neck_z = heads[0, 2], heads[12, 2]
    spine_names = ["spine05", "spine04", "spine03", "spine02", "spine01"]
    # replace spine1..3 by five bones evenly up the back
    idx = {j: i for i, j in enumerate(forecast_rigs.JOINTS)}
    keep = [i for i, j in enumerate(forecast_rigs.JOINTS) if j not in ("spine1", "spine2", "spine3")]
    new_names = [names[i] for i in keep] + spine_names
    new_heads = [heads[i] for i in keep] + [np.array([0, 0, pelvis_z + (neck_z - pelvis_z) * k / 5]) for k in range(5)]
    old_to_new = {old: new for new, old in enumerate(keep)}
    first = len(keep)
    new_parents = []
    for i in keep:
        p = parents[i]
        j = forecast_rigs.JOINTS[i]
        if j == "neck" or forecast_rigs.JOINTS[p] == "spine3":
            new_parents.append(first + 4)                          # below spine01 (the top one)
        else:
            new_parents.append(old_to_new[p] if p >= 0 else -1)
    new_parents += [old_to_new[idx["pelvis"]], first, first + 1, first + 2, first + 3]
    rig = RigArrays.from_heads(new_names, new_parents, np.array(new_heads))
    rig.heads[new_names.index("neck01")] = [0, 0, neck_z]       # a straight back

    spec, _ = jm.detect_joint_map(rig)
    resolved = jm.bind_joint_map(spec, rig)

    assert spec.id == "mpfb"
    assert resolved.interpolated == ("spine1", "spine2", "spine3")
    assert resolved.spine_chain == ["root"] + spine_names + ["neck01"]
    joints = resolved.joints_from_heads(rig.heads)
    for j in ("spine1", "spine2", "spine3"):   # on the straight back, at the SMPL-X fractions of its height
        z = pelvis_z + jm.SPINE_FRACTIONS[j] * (neck_z - pelvis_z)
        assert np.allclose(joints[forecast_rigs.JOINTS.index(j)], [0, 0, z])
    assert any("interpolated" in w for w in resolved.warnings)
    assert jm.validate_pose(resolved, resolved.joints_from_heads(rig.heads)) == []


def test_a_one_to_one_spine_is_read_from_its_bones_and_targets_them_exactly():
    rig = rig_named("smplx")
    resolved = jm.bind_joint_map(jm.preset("smplx"), rig)
    assert resolved.interpolated == ()
    assert np.allclose(resolved.joints_from_heads(rig.heads), rig.heads)
    w = jm.chain_target_weights(resolved)
    chain_joints = [forecast_rigs.JOINTS.index(n) for n in resolved.spine_chain]
    assert np.allclose(w, np.eye(22)[chain_joints])


def test_missing_bones_are_named_with_the_bones_looked_for():
    rig = rig_named("mixamo")
    rig.names[forecast_rigs.JOINTS.index("left_foot")] = "LeftToe"
    with pytest.raises(ForecastError, match=r"left_foot \('LeftToeBase'\)"):
        jm.bind_joint_map(jm.preset("mixamo"), rig, "'Hero'")


def test_left_and_right_swapped_in_the_pose_is_refused():
    rig = rig_named("smplx")
    rig.rest[:, 0, 3] *= -1                     # mirror: the character's left is now on its right
    resolved = jm.bind_joint_map(jm.preset("smplx"), rig)
    with pytest.raises(ForecastError, match="left and right look swapped: left_hip 'left_hip'"):
        jm.validate_pose(resolved, resolved.joints_from_heads(rig.heads), "'Hero'")


def test_a_spine_out_of_order_is_refused():
    rig = rig_named("smplx")
    s1, s3 = forecast_rigs.JOINTS.index("spine1"), forecast_rigs.JOINTS.index("spine3")
    rig.heads[[s1, s3]] = rig.heads[[s3, s1]]
    resolved = jm.bind_joint_map(jm.preset("smplx"), rig)
    with pytest.raises(ForecastError, match="spine2 'spine2' is not above spine1 'spine1'"):
        jm.validate_pose(resolved, resolved.joints_from_heads(rig.heads))


def test_a_bone_mapped_twice_is_refused():
    rig = rig_named("smplx")
    spec = jm.JointMapSpec(id="x", name="x", joints={**jm.preset("smplx").joints, "left_foot": "left_ankle"})
    with pytest.raises(ForecastError, match="mapped to both"):
        jm.bind_joint_map(spec, rig)


def test_a_json_map_round_trips_and_is_used_as_written(tmp_path):
    rig = rig_named("mixamo", lambda n: "Char_" + n)
    spec = jm.JointMapSpec(id="hero", name="Hero rig",
                           joints={j: "Char_" + b for j, b in jm.preset("mixamo").joints.items()})
    path = tmp_path / "hero.json"
    jm.write_joint_map_file(str(path), spec)
    loaded = jm.read_joint_map_file(str(path))
    assert loaded.joints == spec.joints and loaded.name == "Hero rig"
    assert jm.bind_joint_map(loaded, rig).bones["pelvis"] == "Char_Hips"


@pytest.mark.parametrize("content, message", [
    ("{not json", "is not valid JSON"),
    ('{"joints": []}', 'a "joints" object'),
    ('{"joints": {"elbow": "Arm"}}', "unknown joint names elbow"),
    ('{"skeleton": "gtaim21", "joints": {}}', "is for the 'gtaim21' skeleton"),
    ('{"joints": {"pelvis": ""}}', "need a bone name"),
])
def test_bad_json_maps_say_what_is_wrong(tmp_path, content, message):
    path = tmp_path / "map.json"
    path.write_text(content)
    with pytest.raises(ForecastError, match=message) as info:
        jm.read_joint_map_file(str(path))
    assert str(path) in str(info.value)


def test_every_shipped_preset_names_all_non_spine_joints():
    sk_joints = set(forecast_rigs.JOINTS) - {"spine1", "spine2", "spine3"}
    for spec in jm.presets():
        assert sk_joints <= set(spec.joints), spec.id
        json.dumps(spec.to_json())
