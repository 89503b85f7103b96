"""The math behind what a forecast shows: contact-empty tracks, the preview's per-frame values and its
colour ramp (plain numpy, no Blender)."""
from __future__ import annotations

import numpy as np

from addon_source import addon_module

ce = addon_module("write.empties")
cp = addon_module("write.preview")


def contacts(flags: np.ndarray) -> np.ndarray:
    """Contact points [K, J, 4] whose point at frame k, joint j is (k, j, 0) where flagged."""
    k, j = np.indices(flags.shape)
    out = np.stack([k, j, np.zeros_like(k), flags], -1).astype(float)
    out[..., :3] *= flags[..., None]
    return out


def test_tracks_are_made_only_for_joints_that_touch():
    flags = np.zeros((6, 4))
    flags[2:4, 1] = 1
    flags[5, 3] = 1
    tracks = ce.contact_tracks(contacts(flags))
    assert list(tracks.joints) == [1, 3]
    assert tracks.in_contact.tolist() == [[False, False], [False, False], [True, False], [True, False],
                                          [False, False], [False, True]]


def test_out_of_contact_an_empty_holds_its_last_contact_and_before_its_first_the_first():
    flags = np.zeros((7, 1))
    flags[2, 0] = flags[4, 0] = 1
    tracks = ce.contact_tracks(contacts(flags))
    held = tracks.locations[:, 0, 0]          # x = the frame the point was taken from
    assert held.tolist() == [2, 2, 2, 2, 4, 4, 4]


def test_no_contacts_make_no_tracks():
    tracks = ce.contact_tracks(np.zeros((5, 22, 4)))
    assert tracks.joints.shape == (0,) and tracks.locations.shape == (5, 0, 3)


def test_the_ramp_runs_from_indigo_to_red_and_clamps():
    colours = cp.ramp_colours(np.array([-1.0, 0.0, 1.0, 2.0]))
    assert np.allclose(colours[0], colours[1]) and np.allclose(colours[2], colours[3])
    assert colours[1, 2] > colours[1, 0] > colours[1, 1]            # indigo: blue, then red
    assert colours[2, 0] > 10 * colours[2, 2]                        # red
    assert np.all(colours[:, 3] == 1.0)


def test_the_ramp_is_linear_between_its_stops_in_linear_rgb():
    mid = cp.ramp_colours(np.array([0.125]))[0, :3]
    assert np.allclose(mid, (cp.RAMP_LINEAR[0] + cp.RAMP_LINEAR[1]) / 2)
    # sRGB 0.5 is linear 0.214
    assert abs(cp.srgb_to_linear(0.5) - 0.21404) < 1e-4


def test_the_ramp_tells_low_from_high_contact_by_brightness():
    """Readable without hue: perceived luminance rises from no contact to the middle of the ramp."""
    luminance = cp.ramp_colours(np.linspace(0, 0.6, 7))[:, :3] @ np.array([0.2126, 0.7152, 0.0722])
    assert np.all(np.diff(luminance) > 0)


def test_colour_steps_cover_zero_to_one_in_equal_bins():
    v = np.array([-0.5, 0.0, 0.0999, 0.1, 0.55, 0.9, 0.95, 1.0, 3.0], np.float32)
    assert cp.value_bins(v).tolist() == [0, 0, 0, 1, 5, 9, 9, 9, 9]


def test_frame_values_take_the_largest_joint_or_the_chosen_one():
    maps = np.zeros((3, 22, 2), np.float32)
    maps[:, 10, 0] = [0.1, 0.2, 0.3]
    maps[:, 4, 0] = [0.5, 0.0, 0.0]
    assert cp.frame_values(maps, None, 30, 30, 3)[:, 0].tolist() == [0.5, np.float32(0.2), np.float32(0.3)]
    assert cp.frame_values(maps, 10, 30, 30, 3)[:, 0].tolist() == [np.float32(0.1), np.float32(0.2),
                                                                   np.float32(0.3)]


def test_frame_values_at_another_scene_rate_take_the_nearest_model_frame():
    maps = np.arange(60, dtype=np.float32)[:, None, None] * np.ones((1, 22, 1), np.float32)
    at_24 = cp.frame_values(maps, None, 30, 24, 48)[:, 0]
    # scene frame 1 at 24 fps is 1.25 model frames: model frame 1 (index 0); frame 48 is model frame 60
    assert at_24[0] == 0 and at_24[-1] == 59 and len(at_24) == 48
    assert np.all(np.diff(at_24) >= 1)


def test_attribute_names_carry_the_scene_frame():
    assert cp.attribute_name(61) == "contact_map_61" and cp.attribute_name(-3.0) == "contact_map_-3"
