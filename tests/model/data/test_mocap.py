"""load_mocap on a hand-made stick body: units, Y up to Z up, the T-pose frame, 30 fps, the floor."""
from __future__ import annotations

import json

import numpy as np
import pytest

from model.data.mocap import load_mocap
from model.skeleton import SMPLX22

# MotionBuilder-friendly names, centimetres, Y up, arms out (a T-pose at rest): (name, parent, offset).
BODY = [("Hips", None, (0, 0, 0)), ("LowerBack", "Hips", (0, 0, 0)), ("Spine", "LowerBack", (0, 11, 0)),
        ("Spine1", "Spine", (0, 14, 0)), ("Neck", "Spine1", (0, 25, 0)), ("Head", "Neck", (0, 10, 0))]
for side, s in (("Left", 1), ("Right", -1)):
    BODY += [(f"{side}UpLeg", "Hips", (9 * s, -5, 0)), (f"{side}Leg", f"{side}UpLeg", (0, -42, 0)),
             (f"{side}Foot", f"{side}Leg", (0, -42, 0)), (f"{side}ToeBase", f"{side}Foot", (0, -6, 12)),
             (f"{side}Shoulder", "Spine1", (3 * s, 20, 0)), (f"{side}Arm", f"{side}Shoulder", (15 * s, 0, 0)),
             (f"{side}ForeArm", f"{side}Arm", (28 * s, 0, 0)), (f"{side}Hand", f"{side}ForeArm", (26 * s, 0, 0))]


def _bvh(path, unit=1.0, frames=121, hips_height=105.0):
    """Frame 0 the T-pose; then arms down, walking +z (forward, Y up) at 0.6 m/s, 120 fps."""
    order = []                                        # joints in file (depth-first) order

    def block(i, depth):
        name, _, offset = BODY[i]
        order.append(name)
        pad, kids = "  " * depth, [k for k, b in enumerate(BODY) if b[1] == name]
        channels = "6 Xposition Yposition Zposition" if i == 0 else "3"
        lines = [f"{pad}{'ROOT' if i == 0 else 'JOINT'} {name}", pad + "{",
                 f"{pad}  OFFSET {' '.join(str(o / unit) for o in offset)}",
                 f"{pad}  CHANNELS {channels} Zrotation Xrotation Yrotation"]
        lines += [line for k in kids for line in block(k, depth + 1)]
        if not kids:
            lines += [f"{pad}  End Site", pad + "  {", f"{pad}    OFFSET 0 0 0", pad + "  }"]
        return lines + [pad + "}"]
    hierarchy = block(0, 0)
    values = np.zeros((frames, 3 + 3 * len(BODY)))
    values[:, 1] = hips_height / unit
    values[:, 2] = np.arange(frames) / 120 * 60 / unit
    for side, s in (("Left", -1), ("Right", 1)):
        values[1:, 3 + 3 * order.index(f"{side}Arm")] = 80 * s           # Zrotation: arm down
    path.write_text("\n".join(["HIERARCHY", *hierarchy, "MOTION", f"Frames: {frames}", "Frame Time: 0.0083333"]
                              + [" ".join(f"{v:.6f}" for v in row) for row in values]) + "\n")
    return path


def _j(seq, name):
    return seq.joints[:, SMPLX22.index(name)]


def test_a_centimetre_y_up_file_comes_out_in_metres_z_up_on_the_floor(tmp_path):
    seq = load_mocap(_bvh(tmp_path / "walk.bvh"))
    np.testing.assert_allclose(_j(seq, "pelvis")[:, 2], 0.95, atol=1e-5)       # toes (6 cm under ankles) on z = 0
    np.testing.assert_allclose(_j(seq, "head")[:, 2], 0.95 + 0.60, atol=1e-5)
    assert np.all(np.diff(_j(seq, "pelvis")[:, 1]) < 0)                          # +z forward becomes -y


def test_cmu_units_are_found_from_the_body_size(tmp_path):
    cm = load_mocap(_bvh(tmp_path / "cm.bvh"))
    cmu = load_mocap(_bvh(tmp_path / "cmu.bvh", unit=0.0254 / 0.45 * 100))
    np.testing.assert_allclose(cmu.joints, cm.joints, atol=1e-4)


def test_the_t_pose_frame_is_dropped_and_120_fps_become_30(tmp_path):
    seq = load_mocap(_bvh(tmp_path / "walk.bvh", frames=121))
    assert seq.frames == 30 and seq.fps == 30                  # 120 frames after the T-pose: 119/120 s
    assert np.all(_j(seq, "left_wrist")[:, 2] < _j(seq, "left_shoulder")[:, 2] - 0.4)    # arms down
    np.testing.assert_allclose(np.diff(_j(seq, "pelvis")[:, 1]), -0.6 / 30, atol=1e-5)


def test_a_correspondence_file_gives_the_scale_and_the_up_axis(tmp_path):
    mapping = {"pelvis": "Hips", "neck": "Neck", "head": "Head"}
    for side in ("Left", "Right"):
        for ours, theirs in (("hip", "UpLeg"), ("knee", "Leg"), ("ankle", "Foot"), ("foot", "ToeBase"),
                             ("collar", "Shoulder"), ("shoulder", "Arm"), ("elbow", "ForeArm"), ("wrist", "Hand")):
            mapping[f"{side.lower()}_{ours}"] = side + theirs
    corr = tmp_path / "studio.json"
    corr.write_text(json.dumps({"joints": mapping, "spine": ["Spine", "Spine1"], "up": "z", "scale": 0.02}))
    seq = load_mocap(_bvh(tmp_path / "walk.bvh", unit=2.0), correspondence=corr)
    # Read as Z up, the file's y (height) stays y: the pelvis stands 0.95 m from the toes along y.
    np.testing.assert_allclose((_j(seq, "pelvis") - _j(seq, "left_foot"))[:, 1], 0.95, atol=1e-5)


def test_an_unknown_skeleton_asks_for_a_correspondence_file(tmp_path):
    path = tmp_path / "odd.bvh"
    path.write_text("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n"
                    " End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.01\n0 0 0\n")
    with pytest.raises(ValueError, match="correspondence"):
        load_mocap(path)


def test_a_given_capture_rate_and_scale_override_the_file(tmp_path):
    path = _bvh(tmp_path / "walk.bvh", frames=121)           # 1 s at the 120 fps the header says
    plain = load_mocap(path)
    slower = load_mocap(path, fps=60.0, scale=1.3)           # the true rate is 60: the clip lasts 2 s
    # 120 frames after the T-pose: 119/120 s give 30 frames at 30 fps, 119/60 s give 60
    assert (len(plain.joints), len(slower.joints)) == (30, 60)
    leg = lambda s: np.linalg.norm(_j(s, "left_hip") - _j(s, "left_knee"), axis=-1).mean()   # noqa: E731
    assert leg(slower) == pytest.approx(1.3 * leg(plain), rel=1e-4)
    speed = lambda s: np.linalg.norm(_j(s, "pelvis")[-1] - _j(s, "pelvis")[0]) / ((len(s.joints) - 1) / 30)  # noqa: E731
    assert speed(slower) == pytest.approx(1.3 / 2 * speed(plain), rel=0.02)
    for bad in ({"fps": 0.0}, {"fps": float("nan")}, {"scale": -1.0}):
        with pytest.raises(ValueError, match="positive"):
            load_mocap(path, **bad)


def test_the_floor_is_the_lowest_level_the_feet_rest_on_not_a_box_they_stand_on_longer_nor_a_glitch():
    from model.data.mocap import floor_height
    frames = 30 * 5
    j = np.zeros((frames, 22, 3))
    feet = [SMPLX22.index(f"{s}_{p}") for s in ("left", "right") for p in ("ankle", "foot")]
    height = np.full(frames, 0.30)          # 4.3 s standing on a box 30 cm high (93 % of the clip)...
    height[:21] = 0.0                       # ...after 0.7 s on the ground
    height[40:46] = -0.20                   # six frames of a marker glitch, 20 cm below the ground
    j[:, feet, 2] = height[:, None] + np.array([0.08, 0.0, 0.08, 0.0])   # ankle above the foot joint
    assert floor_height(j) == pytest.approx(0.0, abs=1e-6)
    assert floor_height(j[21:]) == pytest.approx(0.30, abs=1e-6)        # a clip all on the box: its top


def test_the_blend_out_of_the_t_pose_is_dropped_with_the_first_frames_at_another_place():
    from model.data.mocap import drop_leading_jumps
    j = np.zeros((240, 22, 3))
    j[:, :, 0] = np.arange(240)[:, None] / 120 * 1.2        # walking at 1.2 m/s
    j[:3, 20, 2] += [1.5, 1.0, 0.5]                          # the wrist falls 1.5 m in 3 frames (54 m/s)
    j[0] += 3.0                                              # and the first frame is somewhere else
    out = drop_leading_jumps(j, 120.0)
    assert len(out) == 240 - 3 and np.array_equal(out, j[3:])
    assert np.array_equal(drop_leading_jumps(j[3:], 120.0), j[3:])
