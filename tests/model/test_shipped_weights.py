"""The weights that ship in model/weights/: small enough, loaded by default, and they forecast a walk
in the demo's room toward where it is going."""
import numpy as np
import pytest

from model.checkpoint import DEFAULT_CONTACT_WEIGHTS, DEFAULT_MOTION_WEIGHTS, WEIGHTS_DIR, read_meta
from model.forecaster import Forecaster
from model.world.demo_world import demo_world
from model.world.surfaces import sample_box_surfaces


def test_the_shipped_weights_fit_the_budget_and_say_what_they_are():
    files = sorted(WEIGHTS_DIR.glob("*.safetensors"))
    assert {f.name for f in files} == {"contact_lite.safetensors", "motion_lite.safetensors",
                                       "motion_nocontact_lite.safetensors"}
    assert sum(f.stat().st_size for f in files) <= 20 * 2 ** 20
    assert (WEIGHTS_DIR / "MODEL_CARD.md").stat().st_size > 1000
    for path, stage in ((DEFAULT_CONTACT_WEIGHTS, "contact"), (DEFAULT_MOTION_WEIGHTS, "motion")):
        meta = read_meta(path)
        assert (meta.stage, meta.skeleton, meta.past, meta.future, meta.num_points) == (stage, "smplx22", 30, 60, 2048)
    for path in files:      # each says how make train made it, as typed in the repository
        assert read_meta(path).extra["command"].startswith("python -m model.train --config lite "), path.name


@pytest.fixture(scope="module")
def forecast():
    world = demo_world(0)
    rng = np.random.default_rng(0)
    points = sample_box_surfaces(world.scene, rng)
    f = world.forecast_frame
    root = world.joints[f, 0]
    near = points[np.linalg.norm(points - root, axis=1) < 2.5]
    out = Forecaster.from_files(device="cpu").forecast(world.joints[f - 29:f + 1], near)
    return world, out


def test_the_default_forecaster_keeps_walking_toward_the_chair(forecast):
    world, out = forecast
    f = world.forecast_frame
    start, end = world.joints[f, 0, :2], out.joints[-1, 0, :2]
    to_chair = world.seat.front - start
    travel = end - start
    assert np.linalg.norm(travel) > 0.5                                   # it walks on, 2 s ahead
    assert travel @ to_chair / (np.linalg.norm(travel) * np.linalg.norm(to_chair)) > 0.7
    assert np.isfinite(out.joints).all() and out.contact_points.shape == (60, 22, 4)


def test_the_forecast_beats_standing_still_on_this_walk(forecast):
    world, out = forecast
    f = world.forecast_frame
    truth = world.joints[f + 1:f + 61, 0]
    model = np.linalg.norm(out.joints[:, 0] - truth, axis=1).mean()
    still = np.linalg.norm(world.joints[f, 0] - truth, axis=1).mean()
    assert model < 0.6 * still
