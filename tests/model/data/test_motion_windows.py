"""Stage 2's training items: contact points found once, turned with the joints, cached, mixed."""
from __future__ import annotations

import pytest
import torch

from model.contact import ContactSpec, contact_maps, contact_points, contact_threshold, nearest_contact_points
from model.contact_net import ContactNet, ContactNetConfig
from model.data.motion_windows import MotionWindows
from model.data.windows import WindowDataset
from model.skeleton import to_model_pose


@pytest.fixture(scope="module")
def windows(walker):
    return WindowDataset([walker(frames=160), walker(frames=130, seed=1)], num_points=300, stride=10)


@pytest.fixture(scope="module")
def stage1():
    torch.manual_seed(0)
    cfg = ContactNetConfig.lite()
    return ContactNet(cfg).eval()


def test_true_contact_points_are_the_nearest_sampled_points_turned_with_the_joints(windows):
    # the walker floats ~1 m above its floor: a 1 m contact distance flags some of its joints
    data = MotionWindows(windows, mix=0.0, contact=ContactSpec(contact_distance=1.0))
    for k in (0, len(windows) - 1):
        item, plain = data[k], windows[k]
        expected = nearest_contact_points(plain["joints"][None, 30:], plain["points"][None], 1.0)[0]
        flag = item["contacts"][..., 3]
        assert torch.equal(flag, expected[..., 3]) and 0 < flag.sum() < flag.numel()
        # the item is turned and shifted: distances from joints to their contact points are kept
        d_item = (item["joints"][30:] - item["contacts"][..., :3]).norm(dim=-1)[flag > 0]
        d_plain = (plain["joints"][30:] - expected[..., :3]).norm(dim=-1)[flag > 0]
        torch.testing.assert_close(d_item, d_plain, atol=3e-3, rtol=0)
        assert not torch.allclose(item["joints"], plain["joints"], atol=1e-3)
        assert torch.all(item["contacts"][..., :3][flag == 0] == 0)


def test_items_are_fixed_per_epoch_and_change_with_it(windows):
    data = MotionWindows(windows, mix=0.0)
    a = data[3]["joints"]
    assert torch.equal(a, data[3]["joints"])
    data.set_epoch(1)
    assert not torch.allclose(a, data[3]["joints"])


def test_the_mix_gives_a_fraction_of_the_windows_stage_one_contact_points(windows, stage1):
    data = MotionWindows(windows, stage1=stage1, mix=0.5, contact=ContactSpec(contact_distance=1.0))
    eps = contact_threshold(1.0, 0.2)
    plain = windows[2]
    with torch.no_grad():
        j, p = plain["joints"][None], plain["points"][None]
        maps = stage1(to_model_pose(j[:, :30], 0), p, contact_maps(j[:, :30], p, 0.2), future_only=True)
        predicted = contact_points(maps, p, eps)[0]
    true = nearest_contact_points(j[:, 30:], p, 1.0)[0]
    assert not torch.equal(predicted[..., 3], true[..., 3])
    sources = []
    for epoch in range(16):
        data.set_epoch(epoch)
        flag = data[2]["contacts"][..., 3]
        sources.append("stage1" if torch.equal(flag, predicted[..., 3]) else
                       "true" if torch.equal(flag, true[..., 3]) else "other")
    assert "other" not in sources and 3 <= sources.count("stage1") <= 13
    wider = MotionWindows(windows, contact=ContactSpec(contact_distance=1.0))
    assert sum(torch.equal(wider[k]["contacts"], data[k]["contacts"]) for k in range(len(windows))) < len(windows)


def test_the_cache_is_read_back_only_for_the_same_windows_and_weights(windows, stage1, tmp_path, walker):
    cache = tmp_path / "motion_windows.pt"
    logs = []
    first = MotionWindows(windows, stage1=stage1, stage1_id="abc", cache=cache, log=logs.append)
    assert cache.exists() and not logs
    again = MotionWindows(windows, stage1=stage1, stage1_id="abc", cache=cache, log=logs.append)
    assert logs and "read from" in logs[-1]
    for k in range(len(windows)):
        assert torch.equal(first[k]["contacts"], again[k]["contacts"])
    logs.clear()
    MotionWindows(windows, stage1=stage1, stage1_id="other weights", cache=cache, log=logs.append)
    other = WindowDataset([walker(frames=160)], num_points=300, stride=10)
    MotionWindows(other, stage1=stage1, stage1_id="other weights", cache=cache, log=logs.append)
    assert not logs


def test_bad_setups_are_refused(windows, walker):
    with pytest.raises(ValueError, match="unaugmented"):
        MotionWindows(WindowDataset([walker()], num_points=100, train=True))
    with pytest.raises(ValueError, match="stage-1 network"):
        MotionWindows(windows, mix=0.5)
    plain = MotionWindows(windows, use_contact=False)
    assert set(plain[0]) == {"joints"}
    # the root at the last observed frame is the origin, moved only by the shift (at most 0.5 m)
    assert 0 < float(plain[0]["joints"][29, 0].abs().max()) <= 0.5 + 1e-6
