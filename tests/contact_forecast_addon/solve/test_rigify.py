"""Rigify generated rigs: the past is read from the DEF- bones, the forecast is keyed on the FK
controls with the limbs switched to FK, Clear gives everything back; rigs whose mapped bones
follow constraints the add-on cannot drive are refused."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import blender_env
import blender_scenes as bs
import forecast_rigs
from addon_source import addon_module

J = forecast_rigs.JOINTS.index
SWITCHES = ("thigh_parent.L", "thigh_parent.R", "upper_arm_parent.L", "upper_arm_parent.R")

# Generating a rig takes seconds, so it is done once, in a child process (bpy 4.5.4 deadlocks at
# exit after rigify_generate, in its sound thread's static destructor: the child leaves with os._exit).
_GENERATE = textwrap.dedent("""
    import os, sys
    import bpy

    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    try:
        bpy.ops.preferences.addon_enable(module="rigify")
    except Exception as e:
        print("no rigify:", e)
    if "rigify" not in bpy.context.preferences.addons:
        sys.stdout.flush()
        os._exit(3)
    bpy.ops.object.armature_human_metarig_add()
    metarig = bpy.context.object
    bpy.ops.pose.rigify_generate()
    bpy.data.objects.remove(metarig)
    bpy.ops.wm.save_as_mainfile(filepath=sys.argv[1])
    sys.stdout.flush()
    os._exit(0)
""")


@pytest.fixture(scope="module")
def rigify_file(blender, tmp_path_factory):
    """A rig Rigify generated from its human metarig, saved to a .blend file."""
    folder = tmp_path_factory.mktemp("rigify")
    path = folder / "rig.blend"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    blender_env.isolate_user_resources(folder / "blender_user", env)
    proc = subprocess.run([sys.executable, "-c", _GENERATE, str(path)], env=env, capture_output=True,
                          text=True, timeout=300)
    if proc.returncode == 3:
        pytest.skip(f"bpy {blender.bpy.app.version_string} has no rigify add-on to generate a rig with")
    assert proc.returncode == 0 and path.exists(), proc.stdout + proc.stderr
    return path


@pytest.fixture(scope="module")
def weights(blender, tmp_path_factory):
    yield from bs.chosen_weights(blender, tmp_path_factory.mktemp("weights"), num_points=256)


def def_bones(blender) -> dict:
    return dict(blender.submodule("contact_forecast_addon.rig.joint_maps").preset("rigify_generated").joints)


def key_control_walk(bpy, rig, frames=range(1, 121, 2), speed=0.05):
    """A slow walk keyed on the controls (keyframe_insert, independent of the add-on's keying): the
    torso travels and bobs, the chest sways, legs and the right arm swing in FK. The legs' FK switch
    is keyed; the right arm is in FK and the left in IK without keys (the generated default)."""
    from mathutils import Quaternion, Vector

    pbs = rig.pose.bones
    fps = bpy.context.scene.render.fps / bpy.context.scene.render.fps_base
    t = np.array([f / fps for f in frames])
    walk = forecast_rigs.walk_pose(t, speed)
    for name in ("thigh_parent.L", "thigh_parent.R"):
        pbs[name]["IK_FK"] = 1.0
        pbs[name].keyframe_insert('["IK_FK"]', frame=1)
    pbs["upper_arm_parent.R"]["IK_FK"] = 1.0
    pbs["upper_arm_parent.L"]["IK_FK"] = 0.0
    torso = pbs["torso"]
    to_local = torso.bone.matrix_local.to_3x3().transposed()
    swings = [("thigh_fk.L", -walk["hip"]), ("thigh_fk.R", walk["hip"]), ("shin_fk.L", walk["knee"]),
              ("shin_fk.R", np.roll(walk["knee"], len(t) // 4)), ("upper_arm_fk.R", walk["arm"]),
              ("forearm_fk.R", walk["elbow"]), ("chest", 0.1 * walk["arm"]), ("neck", 0.05 * walk["arm"])]
    for k, f in enumerate(frames):
        torso.location = to_local @ Vector(walk["root"][k])
        torso.keyframe_insert("location", frame=f)
        for name, angles in swings:
            pbs[name].rotation_quaternion = Quaternion((1, 0, 0), float(angles[k]))
            pbs[name].keyframe_insert("rotation_quaternion", frame=f)


@pytest.fixture
def rigify_walk(blender, rigify_file, weights):
    """The generated rig walking slowly on a floor in a 30 fps scene, at frame 60."""
    bpy = blender.bpy
    bpy.ops.wm.open_mainfile(filepath=str(rigify_file))
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 30, 1.0
    scene.frame_start, scene.frame_end = 1, 200
    rig = bpy.data.objects["rig"]
    key_control_walk(bpy, rig)
    bs.add_floor(bpy)
    scene.frame_set(60)
    return rig


def test_one_step_poses_a_plain_chain_of_controls_exactly():
    """Without Blender: controls that carry their trackers rigidly, each under the one before, reach
    their targets in one step from any start (the parent of each predicted from its carrier)."""
    rigify, rt, rot = addon_module("solve.rigify"), addon_module("rig.arrays"), addon_module("rig.rotations")
    heads = np.array([(0, 0, 1.0), (0, 0.05, 1.5), (0.1, 0.1, 2.0), (0.1, 0.0, 2.3)])
    rest = np.stack([forecast_rigs.bone_matrix(heads[i], heads[i + 1], 0.4 * i) for i in range(3)])
    rig = rt.RigArrays(names=["a", "b", "c"], parents=np.array([-1, 0, 1]), rest=rest,
                       connected=np.array([False, True, True]))
    controls = rigify.RigifyControls(
        driven=[0, 1, 2], trackers=[0, 1, 2], follows=[0, 1, 2], translated=np.array([True, False, False]),
        rest_relative=np.stack([rig.rest_relative(b) for b in range(3)]), held=[], switches=[], size=1.0)

    def pose_of(basis):
        out = []
        for b in range(3):
            parent = out[b - 1] if b else np.eye(4)
            out.append(parent @ rig.rest_relative(b) @ basis[b])
        return np.stack(out)

    g = np.random.default_rng(3)
    wanted = np.broadcast_to(np.eye(4), (3, 4, 4)).copy()
    wanted[:, :3, :3] = rot.quaternion_to_matrix(g.normal(size=(3, 4)))
    wanted[0, :3, 3] = (0.3, -0.2, 0.1)
    start = np.broadcast_to(np.eye(4), (3, 4, 4)).copy()
    carried = np.array([[0, 0, 0], [1.0, 0, 0], [0, 1.0, 0]])       # each parent moves with the control above

    basis, position_error, angle_error = rigify.control_step(controls, rig.parents, (carried, carried),
                                                             pose_of(wanted), pose_of(start), start)

    assert angle_error.min() > 0.1 and position_error[0] > 0.1      # measured at the start
    assert np.allclose(pose_of(basis), pose_of(wanted), atol=1e-9)


def angle(a, b):
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b)))


def def_heads(blender, rig, frame):
    return bs.evaluated_heads(blender.bpy, rig, frame, def_bones(blender))


def worst_direction_and_root(blender, rig, result) -> tuple[float, float]:
    """The largest angle between a DEF- bone (head to its child joint's head) and the keyed joints'
    direction, and the largest root distance, over the forecast frames."""
    worst, root = 0.0, 0.0
    for k, frame in enumerate(result.frames):
        heads = def_heads(blender, rig, frame)
        want = result.joints[k]
        for parent, child in forecast_rigs.PRIMARY.items():
            p, c = J(parent), J(child)
            worst = max(worst, angle(heads[c] - heads[p], want[c] - want[p]))
        root = max(root, float(np.linalg.norm(heads[0] - want[0])))
    return worst, root


def switch_values(bpy, rig, frame) -> list:
    bpy.context.scene.frame_set(frame)
    return [float(rig.pose.bones[name]["IK_FK"]) for name in SWITCHES]


def test_the_rigify_preset_is_detected_and_its_controls_found(blender, rigify_walk):
    m = blender.api.resolve_joint_map(rigify_walk)
    assert m.spec.id == "rigify_generated" and len(m.bones) == 22
    assert m.bones["left_hip"] == "DEF-thigh.L" and m.interpolated == ()


def test_a_forecast_moves_the_deform_bones_along_the_predicted_joints(blender, rigify_walk):
    a = blender.api
    result = a.forecast(blender.bpy.context, rigify_walk, settings=a.ForecastSettings(contact_cleanup=False))

    assert list(result.frames) == list(range(61, 121))
    worst, root = worst_direction_and_root(blender, rigify_walk, result)
    assert worst < 3.0
    assert root < 0.01


def test_a_given_prediction_is_followed_joint_for_joint(blender, rigify_walk):
    """The body turns 40° about its pelvis while it walks 0.6 m and bends its left knee: every joint of
    the DEF- bones lands on the prediction (the rig's bone lengths are the prediction's)."""
    bpy = blender.bpy
    a = blender.api
    last = def_heads(blender, rigify_walk, 60)
    t = np.linspace(0, 1, 30)[:, None, None]
    turn = np.radians(40) * t[:, 0, 0]
    c, s = np.cos(turn), np.sin(turn)
    rz = np.stack([np.stack([c, -s, 0 * c], -1), np.stack([s, c, 0 * c], -1),
                   np.stack([0 * c, 0 * c, 1 + 0 * c], -1)], -2)               # [30, 3, 3]
    knee = last[J("left_knee")]
    bend = np.radians(50) * t[:, 0, 0]
    cb, sb = np.cos(bend), np.sin(bend)
    rx = np.stack([np.stack([1 + 0 * cb, 0 * cb, 0 * cb], -1), np.stack([0 * cb, cb, -sb], -1),
                   np.stack([0 * cb, sb, cb], -1)], -2)
    joints = np.broadcast_to(last, (30, 22, 3)).copy()
    for j in ("left_ankle", "left_foot"):
        joints[:, J(j)] = knee + np.einsum("tij,j->ti", rx, last[J(j)] - knee)
    pelvis = last[0]
    joints = pelvis + np.einsum("tij,tnj->tni", rz, joints - pelvis) + t * np.array([0.0, -0.6, 0.0])

    result = a.key_prediction(bpy.context, rigify_walk, joints,
                              settings=a.ForecastSettings(contact_cleanup=False, blend_frames=0))

    assert np.allclose(result.joints, joints, atol=1e-6)
    worst, root = worst_direction_and_root(blender, rigify_walk, result)
    assert worst < 0.5 and root < 1e-3
    for k, frame in enumerate(result.frames):
        assert np.abs(def_heads(blender, rigify_walk, frame) - joints[k]).max() < 0.01


def test_the_limbs_are_in_fk_over_the_forecast_and_as_the_user_had_them_before(blender, rigify_walk):
    bpy = blender.bpy
    before = {f: switch_values(bpy, rigify_walk, f) for f in (30, 60)}
    assert before[60] == [1.0, 1.0, 0.0, 1.0]
    past = {f: def_heads(blender, rigify_walk, f) for f in (40, 60)}

    result = blender.api.forecast(bpy.context, rigify_walk, settings=blender.api.ForecastSettings(frames=20))

    assert list(result.frames) == list(range(61, 81))
    for f in (61, 70, 80):
        assert switch_values(bpy, rigify_walk, f) == [1.0] * 4
    for f in (30, 60):
        assert switch_values(bpy, rigify_walk, f) == before[f]
    for f in (40, 60):
        assert np.abs(def_heads(blender, rigify_walk, f) - past[f]).max() < 1e-5
    # the forecast keys the FK controls, never the deform or mechanism bones
    paths = {fc.data_path for fc in bs.all_fcurves(bpy, rigify_walk.animation_data.action)}
    bones = {p.split('"')[1] for p in paths if p.startswith("pose.bones")}
    assert {"torso", "thigh_fk.L", "shin_fk.R", "foot_fk.L", "toe_fk.R", "upper_arm_fk.L", "hand_fk.R",
            "shoulder.L", "neck", "head", "spine_fk", "spine_fk.003"} <= bones
    assert not {b for b in bones if b.startswith(("DEF-", "ORG-", "MCH-"))}
    assert 'pose.bones["upper_arm_parent.L"]["IK_FK"]' in paths


def test_clear_gives_back_the_users_fcurves_switches_and_pose(blender, rigify_walk):
    bpy = blender.bpy
    user_action = rigify_walk.animation_data.action
    snapshot = bs.fcurve_snapshot(bpy, user_action)
    ids = {name: sorted(x.name for x in getattr(bpy.data, name))
           for name in ("actions", "objects", "meshes", "collections", "node_groups", "materials")}
    switches = switch_values(bpy, rigify_walk, 60)
    pose = def_heads(blender, rigify_walk, 90)
    bpy.context.scene.frame_set(60)

    blender.api.forecast(bpy.context, rigify_walk)
    assert bs.fcurve_snapshot(bpy, user_action) == snapshot
    bpy.context.scene.frame_set(90)                 # inside the forecast: the left arm is in FK there
    assert float(rigify_walk.pose.bones["upper_arm_parent.L"]["IK_FK"]) == 1.0
    blender.api.clear(bpy.context, rigify_walk)

    assert rigify_walk.animation_data.action == user_action
    assert bs.fcurve_snapshot(bpy, user_action) == snapshot
    assert {name: sorted(x.name for x in getattr(bpy.data, name)) for name in ids} == ids
    assert "contact_forecast" not in rigify_walk.keys()
    # the left arm's switch had no keys: Clear puts its value back, so the arm is in IK again
    assert switch_values(bpy, rigify_walk, 90) == [1.0, 1.0, 0.0, 1.0] == switches
    assert np.abs(def_heads(blender, rigify_walk, 90) - pose).max() < 1e-5


def state(bpy) -> dict:
    """What a refused forecast must leave as it was."""
    out = {name: sorted(x.name for x in getattr(bpy.data, name)) for name in ("actions", "objects", "collections")}
    for obj in bpy.data.objects:
        ad = obj.animation_data
        out[obj.name] = (None if ad is None or ad.action is None else ad.action.name, sorted(obj.keys()))
    for action in bpy.data.actions:
        out["action " + action.name] = bs.fcurve_snapshot(bpy, action)
    out["frame"] = bpy.context.scene.frame_current
    return out


def test_a_constraint_on_a_rigify_control_is_refused_by_name(blender, rigify_walk):
    bpy = blender.bpy
    con = rigify_walk.pose.bones["shin_fk.L"].constraints.new('DAMPED_TRACK')
    con.target, con.subtarget = rigify_walk, "hand_ik.L"
    before = state(bpy)
    with pytest.raises(blender.api.ForecastError, match="'shin_fk.L' .*Damped Track constraint 'Damped Track'"):
        blender.api.forecast(bpy.context, rigify_walk)
    assert state(bpy) == before


def test_a_rigify_rig_without_its_fk_controls_is_refused_by_name(blender, rigify_walk):
    bpy = blender.bpy
    rigify_walk.data.bones["forearm_fk.R"].name = "forearm_custom.R"
    before = state(bpy)
    with pytest.raises(blender.api.ForecastError, match="Rigify generated rig .*'forearm_fk.R'"):
        blender.api.forecast(bpy.context, rigify_walk)
    assert state(bpy) == before


def test_a_rig_whose_mapped_bones_follow_constraints_is_refused_naming_each(blender, blender_scene, weights):
    bpy = blender.bpy
    rig = bs.build_rig(bpy)
    bs.key_walk(bpy, rig)
    bs.add_floor(bpy)
    bpy.context.scene.frame_set(60)
    track = rig.pose.bones["left_knee"].constraints.new('DAMPED_TRACK')
    track.target, track.subtarget = rig, "right_wrist"
    limit = rig.pose.bones["spine2"].constraints.new('LIMIT_ROTATION')
    limit.name = "Stiff back"
    before = state(bpy)

    with pytest.raises(blender.api.ForecastError) as refusal:
        blender.api.forecast(bpy.context, rig)

    message = str(refusal.value)
    assert "'left_knee' (mapped) by its Damped Track constraint 'Damped Track'" in message
    assert "'spine2' (mapped) by its Limit Rotation constraint 'Stiff back'" in message
    assert "cannot drive" in message
    assert state(bpy) == before
