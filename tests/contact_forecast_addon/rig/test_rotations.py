"""Rotation conversions and continuity (rig/rotations.py, numpy only)."""
from __future__ import annotations

import numpy as np
import pytest

from addon_source import addon_module

rot = addon_module("rig.rotations")


def random_rotations(g, n):
    q = g.normal(size=(n, 4))
    return rot.quaternion_to_matrix(q)

@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_euler_round_trip_for_every_order(order):
    m = random_rotations(np.random.default_rng(1), 200)
    e = rot.matrix_to_euler(m, order)
    assert np.allclose(rot.euler_to_matrix(e, order), m, atol=1e-9)

def test_euler_mode_xyz_applies_x_first():
    e = np.array([0.3, -0.4, 1.1])
    rx, ry, rz = (rot.axis_angle_matrix(np.eye(3)[i], e[i]) for i in range(3))
    assert np.allclose(rot.euler_to_matrix(e, "XYZ"), rz @ ry @ rx)
    assert np.allclose(rot.euler_to_matrix(e, "ZYX"), rx @ ry @ rz)

def test_euler_in_gimbal_lock_round_trips():
    m = rot.euler_to_matrix(np.array([0.4, np.pi / 2, 0.3]), "XYZ")
    assert np.allclose(rot.euler_to_matrix(rot.matrix_to_euler(m, "XYZ"), "XYZ"), m, atol=1e-9)

def test_continuous_eulers_never_jump_through_a_full_turn():
    # A bone spinning about Z through several turns: the keyed angle keeps growing, no ±2π jumps.
    angles = np.linspace(0, 5 * np.pi, 80)
    m = rot.axis_angle_matrix(np.broadcast_to([0, 0, 1.0], (80, 3)), angles)
    e = rot.continuous_eulers(m, previous=np.zeros(3), order="XYZ")
    assert np.allclose(e[:, 2], angles, atol=1e-9)
    assert np.abs(np.diff(e, axis=0)).max() < 0.25

def test_compatible_euler_picks_the_solution_nearest_the_previous_value():
    g = np.random.default_rng(2)
    for order in rot.EULER_ORDERS:
        m = random_rotations(g, 50)
        previous = g.uniform(-7, 7, size=(50, 3))
        e = rot.compatible_euler(rot.matrix_to_euler(m, order), previous, order)
        assert np.allclose(rot.euler_to_matrix(e, order), m, atol=1e-9)
        # No 2π offset of any component brings it closer.
        for axis in range(3):
            for k in (-1, 1):
                alt = e.copy()
                alt[:, axis] += 2 * np.pi * k
                assert (np.abs(e - previous).sum(1) <= np.abs(alt - previous).sum(1) + 1e-9).all()

def test_quaternions_round_trip_and_stay_in_one_hemisphere():
    g = np.random.default_rng(3)
    m = random_rotations(g, 100)
    q = rot.matrix_to_quaternion(m)
    assert np.allclose(rot.quaternion_to_matrix(q), m, atol=1e-9)
    path = rot.matrix_to_quaternion(rot.axis_angle_matrix(np.broadcast_to([0, 1.0, 0], (60, 3)),
                                                           np.linspace(0, 4 * np.pi, 60)))
    cont = rot.continuous_quaternions(path, previous=np.array([1.0, 0, 0, 0]))
    assert (np.sum(cont[1:] * cont[:-1], -1) > 0).all() and cont[0] @ [1, 0, 0, 0] > 0

def test_quaternion_signs_follow_the_one_before_for_many_bones_at_once():
    g = np.random.default_rng(5)
    q = g.normal(size=(60, 7, 4))                                    # 60 frames of 7 bones, signs at random
    previous = g.normal(size=(7, 4))
    for before in (previous, None):
        expected, prev = q.copy(), before
        for t in range(len(q)):                                        # the rule, one frame at a time
            if prev is not None:
                expected[t][np.sum(expected[t] * prev, -1) < 0] *= -1
            prev = expected[t]
        assert np.array_equal(rot.continuous_quaternions(q, before), expected)
    square = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [-1.0, 0, 0, 0]])   # a right angle in the middle
    assert np.array_equal(rot.continuous_quaternions(square), square)

def test_axis_angles_change_smoothly():
    angles = np.linspace(-3, 3, 40)
    q = rot.matrix_to_quaternion(rot.axis_angle_matrix(np.broadcast_to([1.0, 0, 0], (40, 3)), angles))
    aa = rot.continuous_axis_angles(q, previous=np.array([-3.0, 1, 0, 0]))
    assert np.allclose(aa[:, 0] * aa[:, 1], angles, atol=1e-9)
    assert np.abs(np.diff(aa, axis=0)).max() < 0.2

def test_rotation_between_turns_one_direction_into_another_even_when_opposite():
    g = np.random.default_rng(4)
    a, b = g.normal(size=(100, 3)), g.normal(size=(100, 3))
    b[0] = -a[0]
    b[1] = a[1]
    r = rot.rotation_between(a, b)
    assert np.allclose(np.einsum("nij,nj->ni", r, rot.normalize(a)), rot.normalize(b), atol=1e-9)
    assert np.allclose(r @ np.swapaxes(r, 1, 2), np.eye(3), atol=1e-9)


# -- a test rig in numpy -------------------------------------------------------------------------------
