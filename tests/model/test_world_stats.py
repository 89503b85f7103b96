import json
import math

import numpy as np
import pytest

from model.data.sequence_io import MotionSequence, save_sequence
from model.skeleton import SMPLX22
from model.world_stats import BONE_NAMES, main, markdown_table, plot, world_statistics

FPS = 30.0
PELVIS_HEIGHT = 0.95
ANKLE_Z = -0.88                 # ankle below the pelvis in the standing template


def template(leg_scale: float = 1.0) -> np.ndarray:
    """[22, 3] joints of a standing stick figure relative to its pelvis: facing +x, left +y, up +z.
    Hip width 0.18 m, thigh and shin 0.40 m each (times leg_scale), upper arm 0.28 m, forearm 0.24 m,
    head 0.70 m above the pelvis."""
    thigh = 0.40 * leg_scale
    offsets = {"pelvis": (0, 0, 0), "spine1": (0, 0, 0.12), "spine2": (0, 0, 0.25), "spine3": (0, 0, 0.38),
               "neck": (0, 0, 0.58), "head": (0, 0, 0.70)}
    for side, y in (("left", 1), ("right", -1)):
        offsets |= {f"{side}_hip": (0, 0.09 * y, -0.08), f"{side}_knee": (0, 0.09 * y, -0.08 - thigh),
                    f"{side}_ankle": (0, 0.09 * y, -0.08 - 2 * thigh),
                    f"{side}_foot": (0.12, 0.09 * y, -0.13 - 2 * thigh),
                    f"{side}_collar": (0, 0.07 * y, 0.52), f"{side}_shoulder": (0, 0.18 * y, 0.52),
                    f"{side}_elbow": (0, 0.18 * y, 0.24), f"{side}_wrist": (0, 0.18 * y, 0.0)}
    return np.array([offsets[name] for name in SMPLX22.joints], float)


def body(path_xy, heading=None, lift=None, shape=None) -> np.ndarray:
    """[F, 22, 3] the template carried along a pelvis path [F, 2], turned to heading [F] (radians from +x),
    the pelvis raised by lift [F] metres."""
    path_xy = np.asarray(path_xy, float)
    frames = len(path_xy)
    heading = np.zeros(frames) if heading is None else np.asarray(heading, float)
    lift = np.zeros(frames) if lift is None else np.asarray(lift, float)
    t = template() if shape is None else shape
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    return np.stack([path_xy[:, :1] + c * t[:, 0] - s * t[:, 1], path_xy[:, 1:] + s * t[:, 0] + c * t[:, 1],
                     (PELVIS_HEIGHT + lift)[:, None] + t[:, 2]], -1)


def straight(speed: float, frames: int) -> np.ndarray:
    return np.c_[speed * np.arange(frames) / FPS, np.zeros(frames)]


def sequence(joints, name: str = "walker") -> MotionSequence:
    return MotionSequence(joints=joints, scene_points=np.zeros((0, 3)), skeleton="smplx22", fps=FPS,
                          scene_id=name, name=name)


def stop_dead(speed: float, moving: int, still: int) -> np.ndarray:
    """A pelvis path moving at `speed` for `moving` frames, then standing at the last of them."""
    x = speed * np.minimum(np.arange(moving + still), moving - 1) / FPS
    return np.c_[x, np.zeros_like(x)]


def test_a_steady_glide_keeps_its_speed_and_never_stops():
    stats = world_statistics([sequence(body(straight(1.2, 300)))])
    assert stats["speed_ratio_windows"] == len(range(0, 300 - 90 + 1, 5))
    assert stats["speed_ratio_median"] == pytest.approx(1.0, abs=1e-5)
    assert stats["speed_ratio_below_0_4"] == 0
    assert stats["stops"] == 0 and stats["stops_per_moving_minute"] == 0
    assert stats["moving_minutes"] == pytest.approx((300 - 4) / FPS / 60)   # the central difference's edges
    assert stats["turn_rate_median_deg_s"] == pytest.approx(0, abs=1e-3)
    assert stats["pelvis_bob_mm"] == pytest.approx(0, abs=1e-3)
    assert world_statistics([sequence(body(straight(0.7, 300)))])["speed_ratio_windows"] == 0   # under 0.8 m/s


def test_a_dead_stop_gives_low_ratios_to_the_windows_that_see_it_coming_and_counts_one_stop():
    # Moving at 1.5 m/s through frame 149, still afterwards: windows starting at 0..120 see 1.5 m/s at
    # their last observed frame; those starting at 100..120 move at most 20 of their 60 future frames.
    stats = world_statistics([sequence(body(stop_dead(1.5, 150, 150)))])
    assert stats["speed_ratio_windows"] == 25
    assert stats["speed_ratio_below_0_4"] == pytest.approx(5 / 25)
    assert min(stats["speed_ratios"]) == 0.0
    assert stats["stops"] == 1
    assert stats["moving_minutes"] == pytest.approx(148 / FPS / 60)
    assert stats["stops_per_moving_minute"] == pytest.approx(1 / stats["moving_minutes"])


def test_a_pause_shorter_than_the_still_time_is_no_stop_but_a_long_one_is():
    def walk_pause_walk(pause: int) -> MotionSequence:
        x1 = stop_dead(1.5, 60, pause)[:, 0]
        x2 = x1[-1] + 1.5 * np.arange(1, 61) / FPS
        return sequence(body(np.c_[np.r_[x1, x2], np.zeros(len(x1) + 60)]))

    assert world_statistics([walk_pause_walk(5)])["stops"] == 0        # 0.17 s still
    assert world_statistics([walk_pause_walk(30)])["stops"] == 1       # 1 s still


def test_resting_again_after_a_slow_shuffle_is_no_second_stop():
    x = np.r_[np.zeros(30), 0.3 * np.arange(1, 31) / FPS, np.full(30, 0.3)]    # still, 0.3 m/s for 1 s, still
    assert world_statistics([sequence(body(np.c_[x, np.zeros(90)]))])["stops"] == 0


def test_pelvis_bob_is_reported_peak_to_peak():
    t = np.arange(300) / FPS
    lift = 0.020 * np.sin(2 * math.pi * 2.0 * t)                      # 2 Hz, 40 mm peak to peak
    stats = world_statistics([sequence(body(straight(1.2, 300), lift=lift))])
    assert stats["pelvis_bob_mm"] == pytest.approx(40, rel=0.10)


def test_bobbing_while_standing_or_running_is_not_walking_bob():
    t = np.arange(300) / FPS
    lift = 0.020 * np.sin(2 * math.pi * 2.0 * t)
    standing = sequence(body(np.zeros((300, 2)), lift=lift))
    running = sequence(body(straight(3.0, 300), lift=lift))
    assert math.isnan(world_statistics([standing, running])["pelvis_bob_mm"])


def test_a_turning_walk_reports_its_turning_rate():
    omega, speed = math.radians(30), 1.2
    heading = omega * np.arange(300) / FPS
    path = speed / omega * np.c_[np.sin(heading), 1 - np.cos(heading)]
    stats = world_statistics([sequence(body(path, heading))])
    assert stats["turn_rate_median_deg_s"] == pytest.approx(30, abs=0.5)
    assert stats["turn_rate_p90_deg_s"] == pytest.approx(30, abs=0.5)


def walking_feet(speed: float, step_frames: int, swing_share: float, hold: int = 0, flicker: bool = False,
                 frames: int = 300, feet=("left", "right")) -> np.ndarray:
    """A glide at `speed` along +x whose ankles (and toes) plant in turn every `step_frames`, the right
    foot half a stride after the left: step length speed * step_frames / 30 along the path. A swinging
    foot rises 0.12 m and may hold still up there for `hold` frames (stepping over something); with
    `flicker` a planted ankle jumps 5 cm for one frame in the double support; feet not in `feet` slide
    along with the pelvis."""
    joints = body(straight(speed, frames))
    stride = 2 * step_frames
    swing = round(swing_share * stride)
    half = (swing - hold) / 2                     # frames of movement either side of the hold
    for foot, side in enumerate(("left", "right")):
        if side not in feet:
            continue
        ankle, toe = SMPLX22.index(f"{side}_ankle"), SMPLX22.index(f"{side}_foot")
        for t in range(frames):
            k, into = divmod(t - foot * step_frames, stride)
            s = into - (stride - swing)           # frames into the swing, negative while planted
            if s < 0:
                progress, height = 0.0, 0.0
            elif s < half:
                progress, height = (1 - math.cos(math.pi * s / half)) / 4, math.sin(math.pi / 2 * s / half)
            elif s < half + hold:
                progress, height = 0.5, 1.0
            else:
                f = (s - half - hold) / half
                progress, height = 0.5 + (1 - math.cos(math.pi * f)) / 4, math.cos(math.pi / 2 * f)
            x = speed * (t - into) / FPS + 0.3 + progress * speed * stride / FPS
            x += 0.05 if flicker and into == stride - swing - 3 else 0.0
            z = PELVIS_HEIGHT + ANKLE_Z + 0.12 * height
            joints[t, ankle, [0, 2]] = x, z
            joints[t, toe, [0, 2]] = x + 0.12, z - 0.05
    return joints


@pytest.mark.parametrize("speed, step_frames, swing_share, hold, flicker, bin_centre", [
    (1.2, 18, 0.4, 0, False, 1.25),     # a walk: 0.72 m steps, swing 40 % of the stride
    (2.4, 12, 0.6, 0, False, 2.5),      # a run: 0.96 m steps, swing 60 %
    (1.2, 18, 0.5, 6, False, 1.25),     # a foot held 0.12 m up for 0.2 s is not planted
    (1.2, 18, 0.4, 0, True, 1.25),      # a plant broken for a frame is one plant, not a step back
])
def test_step_length_is_found_in_its_speed_bin(speed, step_frames, swing_share, hold, flicker, bin_centre):
    stats = world_statistics([sequence(walking_feet(speed, step_frames, swing_share, hold, flicker))])
    (found,) = stats["step_speed_bins"]
    assert found["speed"] == bin_centre
    assert found["step_length_m"] == pytest.approx(speed * step_frames / FPS, abs=0.02)
    assert found["steps"] >= 300 / step_frames - 4                   # every step but those at the ends
    assert np.allclose([s for s, _ in stats["steps"]], speed, atol=0.01)
    assert np.allclose([length for _, length in stats["steps"]], speed * step_frames / FPS, atol=0.02)


def test_a_glide_without_footsteps_or_with_one_foot_stepping_has_no_steps():
    glide = world_statistics([sequence(body(straight(1.2, 300)))])     # both feet slide with the pelvis
    assert glide["step_speed_bins"] == [] and glide["steps"] == []
    limp = world_statistics([sequence(walking_feet(1.2, 12, 0.6, feet=("left",)))])
    assert limp["steps"] == []                                          # left to left is no step


def squatting(share: float, frames: int = 40, depth: float = 0.3) -> np.ndarray:
    """The standing template, its hips lowered by `depth` (knees pushed forward, bones kept) in the first
    `share` of the frames."""
    joints = body(np.zeros((frames, 2)))
    squat = np.arange(frames) < share * frames
    legs = [SMPLX22.index(f"{side}_{j}") for side in ("left", "right") for j in ("knee", "ankle", "foot")]
    upper = [i for i in range(22) if i not in legs]
    joints[np.ix_(squat, upper, [2])] -= depth
    reach = (0.80 - depth) / 2                    # half the hip-to-ankle distance in the squat
    for side in ("left", "right"):
        hip, knee = joints[:, SMPLX22.index(f"{side}_hip")], joints[:, SMPLX22.index(f"{side}_knee")]
        knee[squat, 0] = hip[squat, 0] + math.sqrt(0.40 ** 2 - reach ** 2)
        knee[squat, 2] = hip[squat, 2] - reach
    return joints


def standing(shape: np.ndarray, frames: int = 40, x: float = 0.0) -> np.ndarray:
    return body(np.full((frames, 2), x), shape=shape)


def test_clips_of_one_body_count_once_and_bone_spread_is_the_coefficient_of_variation():
    a, b = template(), template() * 1.1                                 # every bone 1.1 times as long
    stats = world_statistics([sequence(standing(a), "a1"), sequence(standing(a, x=3.0), "a2"),
                              sequence(standing(b), "b")])
    assert stats["bodies"] == 2
    expected = 0.05 / 1.05 * 100                                        # population std / mean of 1, 1.1
    assert stats["bone_length_cv_pct_median"] == pytest.approx(expected, rel=1e-4)
    assert stats["bone_length_cv_pct_max"] == pytest.approx(expected, rel=1e-4)
    assert set(stats["bone_length_cv_pct"]) == set(BONE_NAMES) and len(BONE_NAMES) == 21
    # A uniformly scaled body keeps its proportions: hip 0.18 / leg 0.80, pelvis 0.88 above the ankles
    # / 0.80, arm 0.52 / head 1.58 above the ankles.
    for key, value in (("hip_width_over_leg", 0.18 / 0.80), ("pelvis_height_over_leg", 0.88 / 0.80),
                       ("arm_over_height", 0.52 / 1.58)):
        assert stats[key]["median"] == pytest.approx(value, rel=1e-4)
        assert stats[key]["spread_pct"] == pytest.approx(0, abs=1e-3)


def test_standing_heights_are_the_upright_frames_of_a_body_that_mostly_squats():
    stats = world_statistics([sequence(squatting(0.6))])
    assert stats["pelvis_height_over_leg"]["median"] == pytest.approx(0.88 / 0.80, rel=1e-4)
    assert stats["arm_over_height"]["median"] == pytest.approx(0.52 / 1.58, rel=1e-4)
    assert stats["hip_width_over_leg"]["median"] == pytest.approx(0.18 / 0.80, rel=1e-4)   # bones kept


def test_longer_legs_show_in_the_proportions_spread():
    stats = world_statistics([sequence(standing(template()), "a"), sequence(standing(template(1.1)), "b")])
    hip = stats["hip_width_over_leg"]
    assert hip["max"] == pytest.approx(0.18 / 0.80, rel=1e-4) and hip["min"] == pytest.approx(0.18 / 0.88, rel=1e-4)
    assert hip["median"] == pytest.approx((0.18 / 0.80 + 0.18 / 0.88) / 2, rel=1e-4)
    assert hip["spread_pct"] == pytest.approx(10.0, rel=1e-3)
    pelvis = stats["pelvis_height_over_leg"]                            # (0.08 + leg) / leg
    assert pelvis["min"] == pytest.approx(0.96 / 0.88, rel=1e-4) and pelvis["max"] == pytest.approx(1.1, rel=1e-4)
    assert stats["bone_length_cv_pct_median"] == pytest.approx(0, abs=1e-3)   # only the 6 leg bones differ
    assert stats["bone_length_cv_pct_max"] == pytest.approx(0.04 / 0.84 * 100, rel=1e-3)


def test_short_still_and_empty_worlds_give_nan_and_zero_counts_not_errors():
    short = sequence(body(straight(1.2, 60)), "short")                 # shorter than one window
    tiny = sequence(body(straight(1.2, 3)), "tiny")                     # shorter than a speed estimate
    still = sequence(body(np.zeros((300, 2))), "still")
    stats = world_statistics([short, tiny, still])
    assert stats["speed_ratio_windows"] == 0 and stats["speed_ratios"] == []
    assert math.isnan(stats["speed_ratio_median"]) and math.isnan(stats["speed_ratio_below_0_4"])
    assert world_statistics([tiny, still])["moving_minutes"] == 0
    stats = world_statistics([still])
    assert stats["stops"] == 0 and math.isnan(stats["stops_per_moving_minute"])
    assert math.isnan(stats["turn_rate_median_deg_s"]) and math.isnan(stats["pelvis_bob_mm"])
    assert stats["step_speed_bins"] == [] and stats["bodies"] == 1
    assert math.isnan(stats["bone_length_cv_pct_max"])                  # one body has no spread
    empty = world_statistics([])
    assert empty["bodies"] == 0 and math.isnan(empty["hip_width_over_leg"]["median"])
    json.dumps([stats, empty])


def test_other_skeletons_and_frame_rates_are_refused_with_the_sequence_named():
    seq = sequence(body(straight(1.2, 60)), "fast")
    seq.fps = 60.0
    with pytest.raises(ValueError, match="'fast' is at 60.0 fps"):
        world_statistics([seq])


def test_the_table_has_a_row_per_statistic_and_a_column_per_world(tmp_path):
    glide = world_statistics([sequence(body(straight(1.2, 300)))])
    walk = world_statistics([sequence(walking_feet(1.2, 18, 0.4))])
    still = world_statistics([sequence(body(np.zeros((300, 2))))])
    table = markdown_table({"glide": glide, "walk": walk, "still": still})
    rows = table.strip().splitlines()
    assert rows[0] == "| statistic | glide | walk | still |"
    assert all(row.count("|") == 5 for row in rows)
    cells = {label: values for label, *values in ([c.strip() for c in row.strip("|").split("|")] for row in rows[2:])}
    assert cells["speed ratio, median (windows > 0.8 m/s)"] == ["1.00", "1.00", "–"]
    assert cells["step length at 1.0–1.5 m/s (m)"][1].startswith("0.72 (n=")
    assert "step length at 3.0–4.0 m/s (m)" not in cells                # no world has such steps
    for label in ("turning rate median / p90 (deg/s)", "stops per moving minute", "pelvis bob (mm, peak to peak)",
                  "bodies", "bone-length spread across bodies (CV %, median / max)",
                  "hip width / leg length (median, spread %)", "share of windows below 0.4×"):
        assert label in cells
    plot({"glide": glide, "walk": walk, "still": still}, tmp_path / "w.png")
    assert (tmp_path / "w.png").read_bytes()[:4] == b"\x89PNG"


def test_the_command_line_reads_any_split_folder_and_writes_the_three_files(tmp_path, capsys):
    (tmp_path / "walkers" / "val").mkdir(parents=True)
    save_sequence(tmp_path / "walkers" / "val" / "a.npz", sequence(walking_feet(1.2, 18, 0.4), "a"))
    save_sequence(tmp_path / "walkers" / "val" / "b.npz", sequence(body(stop_dead(1.5, 150, 150)), "b"))
    main(["--data", str(tmp_path / "walkers"), "--split", "val", "--out", str(tmp_path / "out")])
    assert "| statistic | walkers |" in capsys.readouterr().out
    saved = json.loads((tmp_path / "out" / "world_statistics.json").read_text())
    assert saved["split"] == "val" and saved["worlds"]["walkers"]["sequences"] == 2
    assert (tmp_path / "out" / "world_statistics.md").read_text().count("\n|") >= 10
    assert (tmp_path / "out" / "world_statistics.png").stat().st_size > 0
    with pytest.raises(FileNotFoundError, match="no sequence files in"):
        main(["--data", str(tmp_path / "walkers"), "--out", str(tmp_path / "out")])   # no train/


def test_a_column_can_hold_one_motion_type_of_a_folder(tmp_path, capsys):
    types = ("walk", "dance")
    folder = tmp_path / "clips" / "train"
    folder.mkdir(parents=True)
    for name, kind, joints in (("w", 0, body(straight(1.2, 200))), ("d", 1, body(stop_dead(1.5, 100, 100)))):
        seq = sequence(joints, name)
        seq.behaviour, seq.behaviour_names = np.full(seq.frames, kind, np.int8), types
        save_sequence(folder / f"{name}.npz", seq)
    main(["--data", str(tmp_path / "clips"), "--data", f"{tmp_path / 'clips'}:walk", "--out", str(tmp_path / "out")])
    assert "| statistic | clips | clips walk |" in capsys.readouterr().out
    worlds = json.loads((tmp_path / "out" / "world_statistics.json").read_text())["worlds"]
    assert worlds["clips"]["sequences"] == 2 and worlds["clips walk"]["sequences"] == 1
    assert worlds["clips walk"]["speed_ratio_below_0_4"] == 0.0 < worlds["clips"]["speed_ratio_below_0_4"]
    with pytest.raises(SystemExit):
        main(["--data", f"{tmp_path / 'clips'}:run", "--out", str(tmp_path / "out")])
