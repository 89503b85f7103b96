"""The BVH reader on hand-made files whose joint positions are worked out by hand."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from model.data.bvh import read_bvh

TWO_JOINTS = """HIERARCHY
ROOT base
{{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition {rot}
  JOINT arm
  {{
    OFFSET 0 1 2
    CHANNELS {arm_channels}
    End Site
    {{
      OFFSET 3 0 0
    }}
  }}
}}
MOTION
Frames: 1
Frame Time: 0.0083333
{values}
"""


def _r(axis, degrees):
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return {"X": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), "Y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "Z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def _write(tmp_path, rot, values, arm_channels="3 Zrotation Xrotation Yrotation"):
    path = tmp_path / "clip.bvh"
    path.write_text(TWO_JOINTS.format(rot=rot, arm_channels=arm_channels, values=" ".join(map(str, values))))
    return read_bvh(path)


@pytest.mark.parametrize("order", ["".join(p) for p in itertools.permutations("XYZ")])
def test_rotation_channels_compose_in_their_listed_order(tmp_path, order):
    angles = {"X": 30.0, "Y": 45.0, "Z": 60.0}
    rot = " ".join(f"{a}rotation" for a in order)
    motion = _write(tmp_path, rot, [1, 2, 3, *(angles[a] for a in order), 0, 0, 0])
    r = _r(order[0], angles[order[0]]) @ _r(order[1], angles[order[1]]) @ _r(order[2], angles[order[2]])
    np.testing.assert_allclose(motion.positions[0, motion.index("arm")], [1, 2, 3] + r @ [0, 1, 2], atol=1e-12)
    np.testing.assert_allclose(motion.positions[0, motion.index("arm_end")], [1, 2, 3] + r @ [3, 1, 2],
                               atol=1e-12)


def test_a_quarter_turn_about_z_turns_x_into_y(tmp_path):
    motion = _write(tmp_path, "Zrotation Xrotation Yrotation", [0, 0, 0, 0, 0, 0, 90, 0, 0])
    np.testing.assert_allclose(motion.positions[0, motion.index("arm_end")], [0, 4, 2], atol=1e-12)


def test_position_channels_on_a_joint_replace_its_offset(tmp_path):
    motion = _write(tmp_path, "Zrotation Xrotation Yrotation", [1, 2, 3, 0, 0, 0, 7, 8, 9, 0, 0, 0],
                    arm_channels="6 Xposition Yposition Zposition Zrotation Xrotation Yrotation")
    np.testing.assert_allclose(motion.positions[0, motion.index("arm")], [8, 10, 12])
    np.testing.assert_allclose(motion.positions[0, motion.index("arm_end")], [11, 10, 12])


def test_end_sites_are_joints_named_after_their_parent_and_the_frame_time_gives_fps(tmp_path):
    motion = _write(tmp_path, "Zrotation Xrotation Yrotation", [0] * 9)
    assert motion.joints == ("base", "arm", "arm_end") and motion.parents == (-1, 0, 1)
    assert motion.fps == 120.0 and motion.metres_per_unit is None


def test_a_motion_line_with_too_few_values_is_an_error_naming_the_file(tmp_path):
    with pytest.raises(ValueError, match="clip.bvh: 1 frames of 9 channels need 9 values"):
        _write(tmp_path, "Zrotation Xrotation Yrotation", [0] * 8)
