"""The window dataset (issue 3, §6): one class for synthetic, GTA-IM and PROX sequences."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from model.data.windows import WindowDataset


def test_windows_are_90_frames_every_stride_frames(walker):
    seq = walker(frames=200)
    assert len(WindowDataset([seq])) == (200 - 90) // 5 + 1
    assert len(WindowDataset([seq], stride=10)) == (200 - 90) // 10 + 1
    assert WindowDataset([seq])[0]["joints"].shape == (90, 22, 3)


def test_items_are_centred_on_the_root_at_the_last_observed_frame(walker):
    seq = walker()
    ds = WindowDataset([seq], num_points=500)
    for k in (0, 7):
        item = ds[k]
        start = ds.items[k, 1]
        np.testing.assert_allclose(item["origin"], seq.joints[start + 29, 0], atol=1e-6)
        np.testing.assert_allclose(item["joints"][29, 0], 0.0, atol=1e-6)
        np.testing.assert_allclose(item["joints"] + item["origin"], seq.joints[start:start + 90], atol=1e-5)


def test_scene_is_cropped_to_a_2_5_m_ball_around_that_root(walker):
    seq = walker()
    ds = WindowDataset([seq], num_points=4000)
    item = ds[10]
    d = item["points"].norm(dim=-1)
    assert d.max() <= 2.5 + 1e-5
    world = item["points"].numpy() + item["origin"].numpy()
    inside = np.linalg.norm(seq.scene_points - item["origin"].numpy(), axis=1) <= 2.5
    # Every returned point is a scene point of that ball (the ball holds many more than 4000).
    assert inside.sum() > 4000
    nearest = np.min(np.abs(world[:200, None] - seq.scene_points[inside][None]).sum(-1), axis=1)
    assert nearest.max() < 1e-5


def test_points_are_drawn_without_replacement_when_the_crop_has_enough(walker):
    item = WindowDataset([walker()], num_points=5000)[3]
    assert item["points"].shape == (5000, 3)
    assert len(np.unique(item["points"].numpy(), axis=0)) == 5000


def test_points_repeat_only_when_the_crop_has_fewer_than_n(walker):
    few = np.random.default_rng(1).uniform(-1.0, 1.0, (300, 3)) + (1.5, 1.0, 0.5)
    item = WindowDataset([walker(points=few)], num_points=1000)[0]
    pts = item["points"].numpy() + item["origin"].numpy()
    crop = few[np.linalg.norm(few - item["origin"].numpy(), axis=1) <= 2.5]
    assert pts.shape == (1000, 3)
    assert len(np.unique(pts.round(5), axis=0)) == len(crop)          # all of them, plus repeats


def test_windows_with_an_empty_crop_are_left_out(walker):
    far = np.array([[100.0, 100.0, 0.0]] * 10)
    with pytest.raises(ValueError):
        WindowDataset([])
    assert len(WindowDataset([walker(points=far)])) == 0


def test_no_augmentation_at_test_time_and_items_are_reproducible(walker):
    ds = WindowDataset([walker()], num_points=800, train=False, seed=3)
    a, b = ds[5], ds[5]
    assert float(a["yaw"]) == 0.0 and torch.all(a["shift"] == 0)
    assert torch.equal(a["points"], b["points"]) and torch.equal(a["joints"], b["joints"])


def test_training_items_turn_about_z_and_shift_rigidly(walker):
    seq = walker()
    test_item = WindowDataset([seq], num_points=800, train=False, seed=3)[5]
    ds = WindowDataset([seq], num_points=800, train=True, seed=3)
    item = ds[5]
    yaw, shift = float(item["yaw"]), item["shift"].numpy()
    assert 0.0 <= yaw < 2 * np.pi and np.abs(shift).max() <= 0.5
    # The root at the last observed frame lands on the shift; z is not rotated.
    np.testing.assert_allclose(item["joints"][29, 0], shift, atol=1e-5)
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    np.testing.assert_allclose(item["joints"].numpy(), test_item["joints"].numpy() @ rot.T + shift, atol=1e-5)
    # Distances between joints and scene points survive (rotation + translation only); the same
    # points are drawn as at test time.
    def dists(it):
        a, b = it["joints"].reshape(-1, 3).numpy(), it["points"].numpy()
        return np.linalg.norm(a[:, None] - b[None], axis=-1)
    np.testing.assert_allclose(dists(item), dists(test_item), atol=1e-4)
    # Yaws cover the whole turn over many items, and change with the epoch.
    yaws = np.array([float(ds[k]["yaw"]) for k in range(len(ds))])
    assert yaws.max() - yaws.min() > 4.0
    ds.set_epoch(1)
    assert float(ds[5]["yaw"]) != yaw


def test_contact_labels_and_behaviour_follow_the_window(walker):
    seq = walker()
    ds = WindowDataset([seq], num_points=500, train=True, seed=1)
    item = ds[2]
    start = ds.items[2, 1]
    cp = item["contact_points"]
    assert cp.shape == (90, 22, 4)
    flag = cp[..., 3].numpy() > 0
    assert np.array_equal(flag, seq.contact_joint_point[start:start + 90] >= 0)
    # Transformed like the joints: the same rigid motion maps world contact points onto them.
    yaw, shift, origin = float(item["yaw"]), item["shift"].numpy(), item["origin"].numpy()
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    f, j = np.nonzero(flag)
    world = seq.scene_points[seq.contact_joint_point[start + f, j]]
    np.testing.assert_allclose(cp[f, j, :3].numpy(), (world - origin) @ rot.T + shift, atol=1e-4)
    assert torch.equal(item["behaviour"], torch.from_numpy(seq.behaviour[start:start + 90].astype(np.int64)))


def test_one_class_serves_gtaim_sequences_with_their_own_root(walker):
    seq = walker(skeleton="gtaim21", joints=21, root=14, labels=False)
    ds = WindowDataset([seq], num_points=300)
    item = ds[0]
    assert item["joints"].shape == (90, 21, 3) and "contact_points" not in item and "behaviour" not in item
    np.testing.assert_allclose(item["joints"][29, 14], 0.0, atol=1e-6)


def test_batches_collate_with_a_dataloader(walker):
    ds = WindowDataset([walker(), walker(seed=2)], num_points=256, train=True)
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=4, shuffle=True)))
    assert batch["joints"].shape == (4, 90, 22, 3) and batch["points"].shape == (4, 256, 3)
    assert batch["joints"].dtype == torch.float32 and batch["contact_points"].shape == (4, 90, 22, 4)


def test_mixed_skeletons_or_frame_rates_are_refused(walker):
    with pytest.raises(ValueError, match="skeleton"):
        WindowDataset([walker(), walker(skeleton="gtaim21", joints=21, root=14, labels=False)])
    seq = walker()
    seq.fps = 25.0
    with pytest.raises(ValueError, match="fps"):
        WindowDataset([seq])
