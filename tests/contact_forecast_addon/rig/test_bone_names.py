"""Joint maps from what bone names mean (no bpy): the words of a name, the families, ambiguous names,
and maps checked on poses rather than rest poses."""
from __future__ import annotations

import numpy as np
import pytest

import forecast_rigs
from addon_source import addon_module

bn = addon_module("rig.bone_names")
jm = addon_module("rig.joint_maps")
RigArrays = addon_module("rig.arrays").RigArrays
ForecastError = addon_module("errors").ForecastError

SIDE_PARTS = ("hip", "knee", "ankle", "foot", "collar", "shoulder", "elbow", "wrist")
CENTRE = ("pelvis", "spine1", "spine2", "spine3", "neck", "head")
# Each family's names for (pelvis, spine1-3, neck, head) and the left limb joints; right mirrors.
FAMILIES = {
    "Unity humanoid names": (("Hips", "Spine", "Chest", "UpperChest", "Neck", "Head"),
                             ("UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L", "Shoulder_L", "UpperArm_L",
                              "LowerArm_L", "Hand_L")),
    "CMU / Acclaim ASF names": (("hip", "lowerback", "upperback", "thorax", "lowerneck", "head"),
                                ("lfemur", "ltibia", "lfoot", "ltoes", "lclavicle", "lhumerus", "lradius",
                                 "lwrist")),
    "CMU BVH, MotionBuilder names": (("Hips", "LowerBack", "Spine", "Spine1", "Neck", "Head"),
                                     ("LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "LeftShoulder",
                                      "LeftArm", "LeftForeArm", "LeftHand")),
    "CMU BVH, 3ds Max names": (("Hips", "lowerback", "Chest", "Chest2", "lowerneck", "Head"),
                               ("LeftHip", "LeftKnee", "LeftAnkle", "LeftToe", "LeftCollar", "LeftShoulder",
                                "LeftElbow", "LeftWrist")),
    "Daz / Poser names": (("hip", "abdomen", "chest", "chest2", "neck", "head"),
                          ("lThigh", "lShin", "lFoot", "lToe", "lCollar", "lShldr", "lForeArm", "lHand")),
    "Unreal / 3ds Max Biped names": (("Bip01 Pelvis", "Bip01 Spine", "Bip01 Spine1", "Bip01 Spine2",
                                      "Bip01 Neck", "Bip01 Head"),
                                     ("Bip01 L Thigh", "Bip01 L Calf", "Bip01 L Foot", "Bip01 L Toe0",
                                      "Bip01 L Clavicle", "Bip01 L UpperArm", "Bip01 L Forearm",
                                      "Bip01 L Hand")),
}


def _right(name: str) -> str:
    for a, b in (("Left", "Right"), ("_L", "_R"), (" L ", " R ")):
        if a in name:
            return name.replace(a, b)
    return "r" + name[1:] if name[0] == "l" else name


def family_rig(family: str, heads=None, extra=()) -> RigArrays:
    """The test skeleton named as `family` names it, plus unmapped `extra` (name, parent joint) bones."""
    centre, left = FAMILIES[family]
    names = {j: n for j, n in zip(CENTRE, centre)}
    for part, n in zip(SIDE_PARTS, left):
        names[f"left_{part}"], names[f"right_{part}"] = n, _right(n)
    order = [names[j] for j in forecast_rigs.JOINTS]
    heads = forecast_rigs.rest_joints() if heads is None else heads
    parents = list(forecast_rigs.PARENTS)
    heads = list(heads)
    for name, parent in extra:
        order.append(name)
        parents.append(forecast_rigs.JOINTS.index(parent))
        heads.append(heads[forecast_rigs.JOINTS.index(parent)] + 0.01)
    return RigArrays.from_heads(order, parents, np.array(heads))


@pytest.mark.parametrize("name, side, part", [
    ("LeftUpLeg", "left", "upleg"), ("UpperLeg_L", "left", "upperleg"), ("lThigh", "left", "thigh"),
    ("lfemur", "left", "femur"), ("LHipJoint", "left", "hipjoint"), ("mixamorig:RightForeArm", "right", "forearm"),
    ("mixamorig_LeftHand", "left", "hand"), ("Bip01 R Calf", "right", "calf"), ("l_shin", "left", "shin"),
    ("thigh.R", "right", "thigh"), ("lowerback", None, "lowerback"), ("Spine1", None, "spine"),
    ("rhand", "right", "hand"), ("LeftUpLegRoll", "left", "uplegroll"),
])
def test_a_name_is_read_as_a_side_and_a_part(name, side, part):
    assert bn.name_words(name) == (side, part)


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_each_family_is_found_and_named(family):
    rig = family_rig(family, extra=[("LHipJoint", "pelvis"), ("leftEye", "head"), ("LeftHandThumb1", "left_wrist")])
    spec, found = jm.detect_joint_map(rig)
    assert spec.name == family
    expected = dict(zip(forecast_rigs.JOINTS, rig.names))
    assert {j: rig.names[i] for j, i in found.items()} == expected


def test_shoulder_is_the_collar_beside_an_upper_arm_and_the_upper_arm_beside_a_collar():
    unity = family_rig("Unity humanoid names")
    assert bn.detect_by_meaning(unity)[1]["left_collar"] == "Shoulder_L"
    max_names = family_rig("CMU BVH, 3ds Max names")
    assert bn.detect_by_meaning(max_names)[1]["left_shoulder"] == "LeftShoulder"


def test_of_two_bones_meaning_one_joint_the_one_nearer_the_root_wins():
    # Neck then Neck1 (the CMU BVH's upper neck): the neck joint is the first
    rig = family_rig("CMU BVH, MotionBuilder names", extra=[("Neck1", "neck")])
    assert bn.detect_by_meaning(rig)[1]["neck"] == "Neck"
    rig = family_rig("CMU / Acclaim ASF names", extra=[("lhand", "left_wrist")])
    assert bn.detect_by_meaning(rig)[1]["left_wrist"] == "lwrist"


def test_a_full_preset_still_wins_over_the_names_meaning():
    rig = family_rig("CMU BVH, MotionBuilder names")
    rig.names[forecast_rigs.JOINTS.index("spine1")] = "Spine"
    rig.names[forecast_rigs.JOINTS.index("spine2")] = "Spine1"
    rig.names[forecast_rigs.JOINTS.index("spine3")] = "Spine2"
    assert jm.detect_joint_map(rig)[0].id == "mixamo"


def _one_axis_rest(heads: np.ndarray) -> np.ndarray:
    """Every bone along +Y from its parent's head, with its length: a capture vendor's rest."""
    out = np.zeros_like(heads)
    for i, p in enumerate(forecast_rigs.PARENTS):
        if p >= 0:
            out[i] = out[p] + [0, np.linalg.norm(heads[i] - heads[p]), 0]
    return out


def test_a_map_is_checked_on_the_pose_not_on_a_rest_along_one_axis():
    standing = forecast_rigs.rest_joints()
    rig = family_rig("Unity humanoid names", heads=_one_axis_rest(standing))
    spec, _ = jm.detect_joint_map(rig)
    resolved = jm.bind_joint_map(spec, rig)
    assert jm.validate_pose(resolved, standing[None]) == []
    sitting = standing.copy()
    for side in ("left", "right"):   # thighs forward, knees at hip height
        k, a, f = (forecast_rigs.JOINTS.index(f"{side}_{n}") for n in ("knee", "ankle", "foot"))
        h = forecast_rigs.JOINTS.index(f"{side}_hip")
        sitting[k] = sitting[h] + [0, -0.42, 0.02]
        sitting[a] = sitting[k] + [0, 0, -0.42]
        sitting[f] = sitting[a] + [0, -0.13, -0.06]
    assert jm.validate_pose(resolved, np.stack([standing, sitting])) == []


def test_left_and_right_swapped_over_the_past_is_refused_and_a_mirrored_object_is_not():
    rig = family_rig("Unity humanoid names")
    resolved = jm.bind_joint_map(jm.detect_joint_map(rig)[0], rig)
    mirrored = forecast_rigs.rest_joints() * [-1, 1, 1]
    with pytest.raises(ForecastError, match="left and right look swapped: left_hip 'UpperLeg_L'"):
        jm.validate_pose(resolved, np.stack([mirrored] * 5), "'Hero'")
    assert jm.validate_pose(resolved, np.stack([mirrored] * 5), mirrored=True) == []


def test_a_foot_without_a_toe_bone_ends_at_its_tail():
    """A Daz BVH ends each leg at the foot (its End Site is the foot's tail): the toe is that tail."""
    rig = family_rig("Daz / Poser names")
    for side in ("left", "right"):
        toe = forecast_rigs.JOINTS.index(f"{side}_foot")
        rig.names[toe] = rig.names[forecast_rigs.JOINTS.index(f"{side}_ankle")] + "_end"
    spec, found = jm.detect_joint_map(rig)
    assert spec.name == "Daz / Poser names"
    assert spec.joints["left_foot"] == "lFoot_end" and spec.joints["right_foot"] == "rFoot_end"


def test_a_tail_is_posed_with_its_bone():
    rest = np.tile(np.eye(4), (2, 1, 1))
    rest[1, :3, 3] = [0, 0.3, 0]                         # the tail 0.3 along the bone
    rig = RigArrays(["foot", "foot_end"], np.array([-1, 0]), rest, np.array([False, True]), real=1)
    pose = np.eye(4)[None].copy()
    pose[0, :3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # the foot turned 90° about x
    pose[0, :3, 3] = [1, 2, 3]
    full = rig.extend_pose(pose)
    assert full.shape == (2, 4, 4)
    assert np.allclose(full[1, :3, 3], [1, 2, 3.3])
    assert np.allclose(rig.extend_basis(np.eye(4)[None])[1], np.eye(4))


def test_limb_names_without_a_side_take_the_side_their_bone_lies_on():
    """Blender names a mirrored copy `Thigh.001`: the side comes from where the bone is (+X left)."""
    rig = family_rig("Unity humanoid names")
    for j, n in zip(forecast_rigs.JOINTS, list(rig.names)):
        if j.startswith(("left_", "right_")):
            base = n.rsplit("_", 1)[0]
            rig.names[forecast_rigs.JOINTS.index(j)] = base if j.startswith("left_") else base + ".001"
    _, joints = bn.detect_by_meaning(rig)
    assert joints["left_hip"] == "UpperLeg" and joints["right_hip"] == "UpperLeg.001"
    assert joints["right_wrist"] == "Hand.001" and joints["left_collar"] == "Shoulder"
