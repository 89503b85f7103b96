"""The ASF/AMC reader on hand-made files whose joint positions are worked out by hand."""
from __future__ import annotations

import numpy as np
import pytest

from model.data.asf_amc import read_asf_amc

ASF = """# a hand-made skeleton
:version 1.10
:name test
:units
  mass 1.0
  length 0.45
  angle {angle}
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name up
     direction 0 1 0
     length 10
     axis 0 0 0 XYZ
    dof rz
    limits (-180 180)
  end
  begin
     id 2
     name side
     direction 1 0 0
     length 5
     axis 0 0 {quarter} XYZ
    dof rx
  end
  begin
     id 3
     name twist
     direction 1 0 0
     length 2
     axis 0 0 0 XYZ
    dof rz rx
  end
:hierarchy
  begin
    root up twist
    up side
  end
"""


def _files(tmp_path, frames, angle="deg"):
    quarter = "90" if angle == "deg" else str(np.pi / 2)
    (tmp_path / "07.asf").write_text(ASF.format(angle=angle, quarter=quarter))
    amc = tmp_path / "07_01.amc"
    amc.write_text(":FULLY-SPECIFIED\n:DEGREES\n" + "".join(
        f"{k + 1}\n" + "".join(f"{bone} {' '.join(map(str, v))}\n" for bone, v in f.items())
        for k, f in enumerate(frames)))
    return amc


def _at(motion, frame, joint):
    return motion.positions[frame, motion.index(joint)]


def test_a_bone_joint_is_at_its_start_and_leaf_ends_are_joints_too(tmp_path):
    motion = read_asf_amc(_files(tmp_path, [{"root": [1, 2, 3, 0, 0, 0]}]))
    assert motion.joints == ("root", "up", "twist", "side", "twist_end", "side_end")
    np.testing.assert_allclose(_at(motion, 0, "up"), [1, 2, 3])               # starts at the root
    np.testing.assert_allclose(_at(motion, 0, "side"), [1, 12, 3])            # the end of `up`
    np.testing.assert_allclose(_at(motion, 0, "side_end"), [6, 12, 3])


def test_motion_rotates_about_the_bone_axes(tmp_path):
    # up: rz 90 turns (0, 10, 0) to (-10, 0, 0). side's axis is Rz 90, so its rx turns about global y
    # (in up's frame): C Rx(90) C^-1 = Ry(90) takes x to -z, and up's Rz(90) keeps -z.
    motion = read_asf_amc(_files(tmp_path, [{"root": [0] * 6, "up": [90], "side": [90]}]))
    np.testing.assert_allclose(_at(motion, 0, "side"), [-10, 0, 0], atol=1e-12)
    np.testing.assert_allclose(_at(motion, 0, "side_end"), [-10, 0, -5], atol=1e-12)


def test_dof_rotate_in_their_listed_order(tmp_path):
    # twist's dof are "rz rx": rz 90 first (x -> y), then rx 90 (y -> z).
    motion = read_asf_amc(_files(tmp_path, [{"root": [0] * 6, "twist": [90, 90]}]))
    np.testing.assert_allclose(_at(motion, 0, "twist_end"), [0, 0, 2], atol=1e-12)


def test_root_rotation_and_translation_follow_the_root_order(tmp_path):
    motion = read_asf_amc(_files(tmp_path, [{"root": [5, 0, 0, 0, 0, 90]}]))
    np.testing.assert_allclose(_at(motion, 0, "side"), [-5, 0, 0], atol=1e-12)


def test_bones_missing_from_a_frame_have_zero_rotation(tmp_path):
    motion = read_asf_amc(_files(tmp_path, [{"root": [0] * 6, "up": [90]}, {"root": [0] * 6}]))
    np.testing.assert_allclose(_at(motion, 1, "side"), [0, 10, 0], atol=1e-12)


def test_units_say_metres_per_unit_and_radians(tmp_path):
    motion = read_asf_amc(_files(tmp_path, [{"root": [0] * 6, "up": [np.pi / 2]}], angle="rad"))
    assert motion.metres_per_unit == pytest.approx(0.056444, abs=1e-6) and motion.fps == 120
    np.testing.assert_allclose(_at(motion, 0, "side"), [-10, 0, 0], atol=1e-12)


def test_an_amc_without_its_skeleton_says_where_it_looked(tmp_path):
    (tmp_path / "09_01.amc").write_text("1\nroot 0 0 0 0 0 0\n")
    with pytest.raises(FileNotFoundError, match="09.asf"):
        read_asf_amc(tmp_path / "09_01.amc")
