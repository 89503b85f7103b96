"""Travel through large spaces: long walks that go on, and runs with a flight phase."""
from __future__ import annotations

import numpy as np
import pytest

from model.skeleton import SMPLX22
from model.world.activities import stance_at
from model.world.behaviours import walk_segment
from model.world.character import sample_body, template_body
from model.world.feet import SWING
from model.world.locomotion import run_share, sample_gait
from model.world.paths import plan_route
from model.world.timeline import Timeline
from model.world.travel import body_speed, travel, travel_scene, travel_speed

ANKLES = [SMPLX22.index("left_ankle"), SMPLX22.index("right_ankle")]


def _body(seed=3, height=1.75):
    rng = np.random.default_rng(seed)
    for _ in range(200):
        body = sample_body(rng)
        if abs(body.height - height) < 0.03:
            return body, sample_gait(rng, body), rng
    raise AssertionError("no body of that height")


def _straight(speed, metres=24.0):
    body, gait, rng = _body()
    scene = travel_scene(np.random.default_rng(0), "open", speed=3.0)
    start = stance_at(body, gait, scene, 0, np.array((3.0, 3.0)), 0.0)
    route = plan_route(scene, start.pelvis[:2], 0, np.array((3.0 + metres, 3.0)), 0, rng)
    tl = Timeline(body, scene, start)
    tl.add(*walk_segment(body, gait, scene, start, route, speed, None, rng))
    m = tl.finish()
    v = np.linalg.norm(np.gradient(m.joints[:, 0, :2], axis=0), axis=-1) * 30
    steady = np.abs(v - speed) < 0.05
    return body, m, steady


@pytest.mark.parametrize("speed", [1.3, 3.0])
def test_a_run_has_a_flight_phase_and_a_walk_has_none(speed):
    body, m, steady = _straight(speed)
    assert steady.sum() > 60
    flight = np.all(m.foot_state[steady] == SWING, axis=1).mean()
    if speed < 2:
        assert flight == 0.0 and run_share(body, speed) == 0.0
    else:
        assert 0.1 < flight < 0.45 and run_share(body, speed) == 1.0


def test_running_steps_are_as_long_as_people_take_and_the_pelvis_stays_up():
    body, m, steady = _straight(3.0)
    ankles = m.joints[:, ANKLES]
    lands = [p.land for side in m.plants for p in side[1:] if steady[min(p.land, len(steady) - 1)]]
    cadence = (len(lands) - 1) / ((max(lands) - min(lands)) / 30.0)            # steps per second
    step = 3.0 / cadence
    assert 2.4 < cadence < 3.2 and 0.95 < step < 1.35, (cadence, step)       # CMU runs: ~1.27 m at 3-4 m/s
    standing = m.joints[0, 0, 2]
    assert m.joints[steady, 0, 2].min() > 0.75 * standing
    assert np.all(ankles[steady, :, 2] > -0.01)


def test_travel_sequences_keep_going_at_their_speed():
    ratios = []
    for seed in range(4):
        rng = np.random.default_rng([11, seed])
        body, gait = (b := sample_body(rng)), sample_gait(rng, b)
        speed = travel_speed(rng)
        scene = travel_scene(rng, f"t{seed}", speed)
        m = travel(body, gait, scene, rng, 300, speed)
        assert m.joints.shape == (300, 22, 3)
        v = np.linalg.norm(np.diff(m.joints[:, 0, :2], axis=0), axis=-1) * 30
        assert np.median(v) > 0.6 * body_speed(body, speed)                    # up to speed from the start
        ratios.append(v[150:].mean() / v[:150].mean())
    assert np.median(ratios) > 0.8


def test_paces_span_walking_to_running_and_the_fastest_fit_the_legs():
    rng = np.random.default_rng(0)
    speeds = np.array([travel_speed(rng) for _ in range(400)])
    assert speeds.min() >= 0.5 and speeds.max() <= 4.0 and (speeds > 2.6).mean() > 0.15
    short, _, _ = _body(height=1.55)
    assert body_speed(short, 4.0) < 3.6                                         # a Froude number of 1.7


@pytest.mark.parametrize("froude", [0.26, 0.29, 0.31, 0.36, 0.41, 0.5])
def test_around_the_walk_to_run_switch_the_legs_keep_the_body_up(froude):
    # A walk's footfalls with a run's swing (a foot in the air about one step period, no flight) left
    # the stance legs no reach: a 1.9 m body at Froude 0.41 (1.88 m/s) sank to 8 cm above the floor.
    body = template_body(1.9)
    gait = sample_gait(np.random.default_rng(1), body)
    scene = travel_scene(np.random.default_rng(0), "open", speed=3.0)
    speed = float(np.sqrt(froude * 9.81 * body.leg_length.mean()))
    rng = np.random.default_rng(2)
    start = stance_at(body, gait, scene, 0, np.array((3.0, 3.0)), 0.0)
    route = plan_route(scene, start.pelvis[:2], 0, np.array((25.0, 3.0)), 0, rng)
    tl = Timeline(body, scene, start)
    tl.add(*walk_segment(body, gait, scene, start, route, speed, None, rng))
    m = tl.finish()
    assert m.joints[:, 0, 2].min() > 0.6 * m.joints[0, 0, 2]
