"""When the contact cleanup pins a limb, by its mode (solve/contact_modes.py, numpy only)."""
from __future__ import annotations

import numpy as np

from addon_source import addon_module

modes = addon_module("solve.contact_modes")


def floor_and_table(step=0.05):
    """Points on a floor (z = 0) around the origin and on a table top (z = 0.75) at x in [1, 2]."""
    xs = np.arange(-2.0, 2.0 + 1e-9, step)
    gx, gy = np.meshgrid(xs, xs)
    floor = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], 1)
    table = floor[(floor[:, 0] >= 1.0) & (np.abs(floor[:, 1]) <= 0.5)] + [0, 0, 0.75]
    return np.concatenate([floor, table])


def test_auto_pins_flagged_frames_only_while_the_limb_is_near_its_contact_point():
    k = 10
    positions = np.zeros((k, 3)) + np.arange(k)[:, None] * [0.02, 0, 0]          # moving away, 2 cm a frame
    flags = np.r_[np.ones(8, bool), np.zeros(2, bool)]
    pinned, where = modes.limb_pins("AUTO", positions, flags, np.zeros((k, 3)), np.zeros((0, 3)), 0.05)
    assert pinned.tolist() == [True, True, True, False, False, False, False, False, False, False]
    assert np.allclose(where, 0)


def test_always_pins_to_the_nearest_surface_within_the_cleanup_distance_and_never_pins_nothing():
    scene = floor_and_table()
    positions = np.array([[0.01, 0.02, 0.03], [0.0, 0.0, 0.2], [1.5, 0.0, 0.77]])
    pinned, where = modes.limb_pins("ALWAYS", positions, np.zeros(3, bool), np.zeros((3, 3)), scene, 0.05)
    assert pinned.tolist() == [True, False, True]
    assert np.allclose(where, positions)                   # held where it is, above the surface
    never, _ = modes.limb_pins("NEVER", positions, np.ones(3, bool), positions, scene, 0.05)
    assert not never.any()


def test_ground_pins_feet_to_steps_near_the_floor_they_stood_on_never_to_a_table_top():
    step = np.array([[x, y, 0.2] for x in np.arange(-1.0, -0.5, 0.05) for y in np.arange(-0.2, 0.2, 0.05)])
    scene = np.concatenate([floor_and_table(), step])
    positions = np.array([[0.3, 0.0, 0.02],      # on the floor
                          [1.5, 0.0, 0.76],      # on the table top, as the network put it
                          [-0.8, 0.0, 0.22],     # on a 20 cm step
                          [0.3, 0.0, 0.3]])      # in the air
    stood_on = modes.foot_surface(np.array([[0.0, 0.0, 0.03]]), scene)[0]
    assert np.isclose(stood_on, 0.0)
    pinned, where = modes.limb_pins("GROUND", positions, np.ones(4, bool), positions, scene, 0.05, stood_on)
    assert pinned.tolist() == [True, False, True, False]
    assert np.allclose(where, positions)
