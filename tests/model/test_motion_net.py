import numpy as np
import pytest
import torch

from model.motion_net import MotionNet, MotionNetConfig, motion_loss, start_as_ablation
from model.skeleton import to_model_pose


def _batch(b=4, j=22, seed=0):
    g = torch.Generator().manual_seed(seed)
    joints = torch.randn(b, 90, j, 3, generator=g).cumsum(1) * 0.02
    joints = joints - joints[:, 29:30, :1]
    cont = torch.zeros(b, 60, j, 4)
    cont[:, :, 7] = torch.cat([joints[:, 30:, 7] - torch.tensor([0, 0, 0.05]), torch.ones(b, 60, 1)], -1)
    return joints, cont


def test_paper_motion_network_has_the_authors_parameter_count_at_21_joints():
    net = MotionNet(MotionNetConfig.paper(num_joints=21, root=14))
    assert sum(p.numel() for p in net.parameters() if p.requires_grad) == 490_227


def test_without_contacts_the_ablation_drops_the_contact_encoder():
    net = MotionNet(MotionNetConfig(num_joints=21, root=14, use_contact=False))
    n = sum(p.numel() for p in net.parameters())
    # cont_enc + cont_gru (10,880 + 99,072), 128 inputs of g_w1 and 84 inputs of out_enc go away
    assert n == 490_227 - 10_880 - 99_072 - 128 * 128 - 84 * 128
    y, root = net(torch.randn(2, 30, 63))
    assert y.shape == (2, 60, 63) and root.shape == (2, 90, 3)


def test_predicted_root_slot_follows_the_root_path():
    net = MotionNet(MotionNetConfig()).eval()
    joints, cont = _batch()
    y, root = net(to_model_pose(joints[:, :30], 0), cont)
    assert torch.allclose(y[:, :, :3], root[:, 30:])


def test_motion_loss_terms_match_equations_10_to_12_by_hand():
    cfg = MotionNetConfig()
    joints, cont = _batch(b=2)
    y = to_model_pose(joints[:, 30:], 0) + 0.01
    root = joints[:, :, 0] + 0.02
    y[:, :, :3] = root[:, 30:]
    out = motion_loss(y, root, joints, cont, cfg)
    assert torch.isclose(out["root"], torch.tensor(3 * 0.02 ** 2))
    assert torch.isclose(out["local"], torch.tensor(3 * 0.01 ** 2), rtol=1e-4)
    # joint 7 predicted at true + 0.03 (root +0.02, local +0.01); contact 5 cm below the truth
    d2 = 0.03 ** 2 * 2 + (0.03 + 0.05) ** 2
    assert torch.isclose(out["contact"], torch.tensor(d2 / 22), rtol=1e-4)
    assert torch.isclose(out["loss"], out["root"] + out["local"] + 0.1 * out["contact"])
    # The distance itself instead of its square: what the path and pose errors measure.
    l2 = motion_loss(y, root, joints, cont, cfg, distance="l2")
    assert torch.isclose(l2["root"], torch.tensor(np.sqrt(3) * 0.02, dtype=torch.float32), rtol=1e-4)
    assert torch.isclose(l2["local"], torch.tensor(np.sqrt(3) * 0.01, dtype=torch.float32), rtol=1e-3)
    assert torch.isclose(l2["contact"], out["contact"])
    with pytest.raises(ValueError, match="distance"):
        motion_loss(y, root, joints, cont, cfg, distance="l1")


def test_gradients_reach_every_parameter():
    net = MotionNet(MotionNetConfig())
    joints, cont = _batch()
    y, root = net(to_model_pose(joints[:, :30], 0), cont)
    motion_loss(y, root, joints, cont, net.config)["loss"].backward()
    missing = [n for n, p in net.named_parameters() if p.grad is None or p.grad.abs().sum() == 0]
    assert not missing


def _fit_tiny_batch(steps: int) -> list[float]:
    """The losses of `steps` Adam steps on one fixed batch of two windows, from a fixed start, on one
    thread (its own seed and thread count, restored after: the result does not depend on what ran before)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with torch.random.fork_rng():
            torch.manual_seed(0)
            net = MotionNet(MotionNetConfig())
        joints, cont = _batch(b=2, seed=3)
        pose = to_model_pose(joints[:, :30], 0)
        opt = torch.optim.Adam(net.parameters(), lr=3e-3)
        losses = []
        for _ in range(steps):
            y, root = net(pose, cont)
            loss = motion_loss(y, root, joints, cont, net.config)["loss"]
            losses.append(loss.item())
            opt.zero_grad()
            loss.backward()
            opt.step()
        return losses
    finally:
        torch.set_num_threads(threads)


def test_motion_network_overfits_a_tiny_batch():
    losses = _fit_tiny_batch(100)
    # The untrained net starts at zero velocity (near-zero residual outputs); it must fit far below it.
    # Adam oscillates near the end (0.007-0.009 here, from 0.095): the mean of the last ten steps is
    # compared, with room for another platform's arithmetic; a net that cannot learn stays near 0.095.
    settled = sum(losses[-10:]) / 10
    assert settled < losses[0] / 6, (losses[0], settled)


def _turn(x, yaw):
    c, s = torch.cos(torch.tensor(yaw)), torch.sin(torch.tensor(yaw))
    rot = torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return (x.reshape(*x.shape[:-1], -1, 3) @ rot.T).reshape(x.shape)


def test_the_canonical_network_forecasts_a_turned_window_turned():
    torch.manual_seed(0)
    joints = torch.randn(2, 30, 22, 3).cumsum(1) * 0.02
    cont = torch.rand(2, 60, 22, 4)
    cont[..., 3] = (cont[..., 3] > 0.5).float()
    cont[..., :3] *= cont[..., 3:]
    turned_cont = torch.cat([_turn(cont[..., :3], 1.1), cont[..., 3:]], -1)
    for canonical, equal in ((True, True), (False, False)):
        torch.manual_seed(1)
        net = MotionNet(MotionNetConfig(canonical=canonical)).eval()
        with torch.no_grad():
            y, root = net(to_model_pose(joints, 0), cont)
            y2, root2 = net(to_model_pose(_turn(joints, 1.1), 0), turned_cont)
        assert torch.allclose(_turn(y, 1.1), y2, atol=1e-5) is equal
        assert torch.allclose(_turn(root, 1.1), root2, atol=1e-5) is equal


def test_checkpoints_from_before_the_canonical_frame_keep_the_world_frame():
    cfg = MotionNetConfig.lite().to_dict()
    assert cfg["canonical"] is True
    del cfg["canonical"], cfg["hips"]
    assert MotionNetConfig.from_dict(cfg).canonical is False


def test_a_contact_network_started_as_the_ablation_forecasts_as_it_whatever_the_contacts():
    torch.manual_seed(0)
    cfg = MotionNetConfig.lite()
    cfg.use_contact = False
    ablation = MotionNet(cfg)
    for p in ablation.parameters():        # away from the near-zero start, so a wrong column shows
        p.data += 0.05 * torch.randn_like(p)
    net = MotionNet(MotionNetConfig.lite())
    net.load_state_dict(start_as_ablation(net, ablation.state_dict()))
    joints = torch.randn(3, 30, 22, 3).cumsum(1) * 0.02
    pose = to_model_pose(joints, 0)
    cont = torch.rand(3, 60, 22, 4)
    with torch.no_grad():
        want = ablation.eval()(pose)
        for contacts in (cont, torch.zeros_like(cont)):
            got = net.eval()(pose, contacts)
            assert all(torch.allclose(g, w, atol=1e-4) for g, w in zip(got, want))   # float32 rounding
        # a plain contact network of the same seed does not
        other = MotionNet(MotionNetConfig.lite()).eval()(pose, cont)
        assert not torch.allclose(other[1], want[1], atol=1e-3)
    with pytest.raises(ValueError, match="not of the w/o-contact"):
        start_as_ablation(net, net.state_dict())
