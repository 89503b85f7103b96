"""What the past window tells before forecasting (read/past_checks.py, numpy only)."""
from __future__ import annotations

import numpy as np

import forecast_rigs
from addon_source import addon_module

rt = addon_module("read.past_checks")


def test_stepped_blocking_is_recognised_and_smooth_motion_is_not():
    t = np.arange(30)
    smooth = np.zeros((30, 22, 3))
    smooth[..., 0] = (t * 0.02)[:, None]
    stepped = smooth.copy()
    stepped[..., 0] = ((t // 4) * 0.08)[:, None]
    assert not rt.looks_stepped(smooth)
    assert rt.looks_stepped(stepped)
    assert not rt.looks_stepped(np.zeros((30, 22, 3)))

def test_body_height_of_the_test_character_is_human():
    joints = forecast_rigs.rest_joints()
    assert 1.5 < rt.body_height(joints) < 1.95
    assert rt.body_height(joints * 100) > 100
