"""The numpy side of the demo's pictures (contact_forecast_addon/dev/demo_pictures.py): what counts
as a marker's red, where the camera stands, and how the filmstrip is laid out."""
import numpy as np

from contact_forecast_addon.dev import demo_pictures as pictures
from contact_forecast_addon.dev.demo_scene import BODY_COLOUR, BOX_COLOURS


def display(linear) -> np.ndarray:
    c = np.asarray(linear, float)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


def test_the_shaded_marker_is_red_and_nothing_else_in_the_demo_is():
    shades = np.array([0.35, 0.6, 1.0])[:, None] * display(pictures.MARKER_RED)
    assert pictures.is_marker_red(shades).all()
    others = [BODY_COLOUR, pictures.PAST_COLOUR, pictures.PAST_PATH_COLOUR, pictures.FORECAST_PATH_COLOUR,
              *BOX_COLOURS.values(), *[c for _, c in pictures.MAP_RAMP]]
    lit = np.array([0.3, 0.7, 1.0, 1.3])[:, None, None] * display(np.array(others))[None]
    assert not pictures.is_marker_red(np.clip(lit, 0, 1)).any()


def test_red_pixels_are_counted():
    image = np.full((4, 5, 3), 0.5)
    image[1, 2] = image[3, 0] = (0.8, 0.05, 0.04)
    assert pictures.red_pixel_count(image) == 2


def test_the_camera_stands_where_every_point_is_in_view():
    rng = np.random.default_rng(0)
    points = rng.uniform([-2, -1, 0], [2, 1, 1.8], (200, 3))
    target = 0.5 * (points.min(0) + points.max(0))
    w = np.array([0.0, 1.0, -1.0]) / np.sqrt(2)
    half_width, aspect = 0.6, 16 / 9
    d = pictures.view_distance(points, target, w, half_width, aspect, margin=1.0)
    right = np.cross(w, [0, 0, 1]) / np.linalg.norm(np.cross(w, [0, 0, 1]))
    up = np.cross(right, w)
    q = points - (target - d * w)
    depth = q @ w
    x, y = (q @ right) / depth / half_width, (q @ up) / depth / (half_width / aspect)
    assert (depth > 0).all() and np.abs(x).max() <= 1 + 1e-9 and np.abs(y).max() <= 1 + 1e-9
    assert np.isclose(max(np.abs(x).max(), np.abs(y).max()), 1.0)          # and no farther back


def test_a_line_of_sight_through_a_wall_is_blocked_and_one_over_it_is_not():
    wall = np.array([[1.0, -5.0, 0.0, 1.2, 5.0, 2.5]])
    a = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 4.0], [3.0, 0.0, 1.0]])
    b = np.array([[3.0, 0.0, 1.0], [3.0, 0.0, 3.0], [5.0, 0.0, 1.0]])
    assert pictures.segments_hit_boxes(a, b, wall).tolist() == [True, False, False]


def test_the_view_avoids_a_wall_in_the_preferred_direction():
    points = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 1.7]])
    wall = np.array([[-0.5, -3.5, 0.0, 1.5, -3.3, 2.5]])           # on the preferred side (-y), 2.5 m high
    cam, target = pictures.choose_view(points, points, np.array([0.0, -1.0]), wall, 0.5, 16 / 9)
    assert not pictures.segments_hit_boxes(cam[None], target[None], wall).any()
    assert np.allclose(target, [0.5, 0.0, 0.85])


def test_the_filmstrip_is_the_panels_side_by_side_with_gaps():
    panels = [np.full((3, 4, 3), k / 5, np.float32) for k in range(5)]
    strip = pictures.side_by_side(panels, gap=2)
    assert strip.shape == (3, 5 * 4 + 4 * 2, 3)
    assert pictures.filmstrip_size((4, 3), gap=2) == (28, 3)
    assert np.all(strip[:, 6:10] == 0.2) and np.all(strip[:, 4:6] == 1.0)
