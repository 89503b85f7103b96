import numpy as np

from model.metrics import at_horizons, bootstrap_intervals, error_table, horizon_columns, path_error, pose_error


def _walk(t=60, j=3):
    x = np.zeros((1, t, j, 3), np.float32)
    x[..., 0] = np.arange(t)[None, :, None] * 0.01
    x[:, :, 1:, 2] = 0.5
    return x


def test_path_error_is_the_root_offset_in_mm():
    true = _walk()
    pred = true.copy()
    pred[:, :, 0, 1] += 0.1                     # root 10 cm off sideways
    assert np.allclose(path_error(pred, true, root=0), 100.0, atol=1e-3)


def test_pose_error_ignores_a_rigid_translation_of_the_whole_body():
    true = _walk()
    pred = true + np.array([0.3, -0.2, 0.1], np.float32)
    assert np.allclose(pose_error(pred, true, root=0), 0.0, atol=1e-3)
    assert np.allclose(path_error(pred, true, root=0), 1000 * np.sqrt(0.14), atol=1e-2)


def test_pose_error_averages_the_non_root_joints():
    true = _walk()
    pred = true.copy()
    pred[:, :, 1, 2] += 0.03                    # one of two non-root joints 3 cm off
    assert np.allclose(pose_error(pred, true, root=0), 15.0, atol=1e-3)


def test_horizons_pick_future_frames_15_30_45_60_and_the_mean():
    per = np.arange(1, 61, dtype=float)
    h = at_horizons(per)
    assert (h["0.5s"], h["1.0s"], h["1.5s"], h["2.0s"]) == (15.0, 30.0, 45.0, 60.0)
    assert h["mean"] == 30.5


def test_error_table_grows_linearly_for_a_linearly_drifting_root():
    true = _walk()
    pred = true.copy()
    pred[:, :, :, 1] += (np.arange(1, 61) * 0.002)[None, :, None]   # 2 mm per frame, whole body
    tab = error_table(pred, true, root=0)
    assert abs(tab["path"]["2.0s"] - 120.0) < 1e-2 and abs(tab["path"]["0.5s"] - 30.0) < 1e-2
    assert tab["pose"]["mean"] < 1e-3


def test_horizon_columns_are_the_per_window_values_at_horizons_takes_means_of():
    per = np.arange(2 * 60, dtype=float).reshape(2, 60)
    cols = horizon_columns(per)
    assert list(cols) == list(at_horizons(per.mean(0)))
    assert cols["0.5s"].tolist() == [14.0, 74.0] and cols["mean"].tolist() == [29.5, 89.5]


def test_the_bootstrap_draws_whole_clips_so_many_windows_of_one_clip_do_not_narrow_the_interval():
    # Two clips: one of 50 windows with error 10, one of 50 with error 30. Drawn by clip, a resample
    # is either clip alone (mean 10 or 30) or both (20): the interval spans 10..30. Drawn by window,
    # the 100 windows would give a narrow interval around 20.
    per = np.repeat([[10.0], [30.0]], 50, axis=0) * np.ones((1, 60))
    by_clip = bootstrap_intervals(per, np.repeat([0, 1], 50), draws=4000)
    by_window = bootstrap_intervals(per, np.arange(100), draws=4000)
    assert by_clip["mean"] == [10.0, 30.0]
    assert 17.0 < by_window["mean"][0] < 20.0 < by_window["mean"][1] < 23.0
    assert np.isnan(bootstrap_intervals(per, np.zeros(100)).get("mean")).all()     # one clip: no interval
