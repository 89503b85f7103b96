"""Stage 1, the contact network (paper §3.2, eq. 3-7; docs/method.md §5)."""
import json

import numpy as np
import pytest
import torch

from model.contact import contact_maps
from model.contact_net import ContactNet, ContactNetConfig, contact_loss
from model.dct import dct_matrix, idct_matrix, pad_index
from model.skeleton import to_model_pose

J = 22


def trainable(module):
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def inputs(b, n, seed=0, motion=(0.3, 0.1, 0.0)):
    """A tiny scene and a straight-line motion: (pose, points, past maps, all 90 maps)."""
    g = torch.Generator().manual_seed(seed)
    points = torch.rand(b, n, 3, generator=g) * 2 - 1
    t = torch.linspace(0, 1, 90)[None, :, None, None]
    joints = (torch.rand(b, 1, J, 3, generator=g) * 2 - 1) * 0.8 + t * torch.tensor(motion)
    maps = contact_maps(joints, points, 0.2)                        # [B, 90, J, N]
    return to_model_pose(joints[:, :30], 0), points, maps[:, :30], maps


def test_paper_config_has_the_authors_parameter_count():
    assert trainable(ContactNet(ContactNetConfig.paper(num_joints=21))) == 15_231_652


def test_paper_config_block_parameter_counts_match_the_reference():
    net = ContactNet(ContactNetConfig.paper(num_joints=21))
    assert [trainable(m) for m in net.sa] == [1_110_144, 1_846_656, 1_863_424, 265_984]
    assert [trainable(m) for m in net.fp] == [3_919_616, 3_788_544, 1_944_960, 322_560]
    assert [trainable(net.x_enc), trainable(net.x_gru), trainable(net.out_mlp)] == \
        [8_192, 99_072, 62_500]


def test_lite_net_is_small_enough_to_ship():
    assert trainable(ContactNet(ContactNetConfig.lite())) < 2_000_000


def test_forward_gives_maps_for_all_past_and_future_frames():
    net = ContactNet(ContactNetConfig.lite()).eval()
    pose, points, past, _ = inputs(2, 300)
    with torch.inference_mode():
        out = net(pose, points, past)
    assert out.shape == (2, 90, J, 300)
    assert torch.isfinite(out).all()


def test_input_coefficients_are_dct_major_joint_minor():
    net = ContactNet(ContactNetConfig.lite())
    _, _, past, _ = inputs(1, 50)
    coeffs = net.input_coefficients(past)                           # [1, L*J, N]
    padded = past[0, pad_index(30, 60)].double().numpy()            # [90, J, N]
    expect = np.einsum("lt,tjn->ljn", dct_matrix(90)[:20], padded)
    assert coeffs.shape == (1, 20 * J, 50)
    np.testing.assert_allclose(coeffs[0, 7 * J + 5].numpy(), expect[7, 5], atol=1e-5)
    np.testing.assert_allclose(coeffs[0].numpy(), expect.reshape(20 * J, 50), atol=1e-5)


def test_zero_head_returns_the_idct_of_the_padded_past_dct():
    net = ContactNet(ContactNetConfig.lite()).eval()
    torch.nn.init.zeros_(net.out_mlp[-1].weight)
    torch.nn.init.zeros_(net.out_mlp[-1].bias)
    pose, points, past, _ = inputs(2, 120)
    with torch.inference_mode():
        out = net(pose, points, past).numpy()
    padded = past[:, pad_index(30, 60)].double().numpy()            # [B, 90, J, N]
    projection = idct_matrix(90)[:, :20] @ dct_matrix(90)[:20]      # eq. 6 with a zero residual
    expect = np.einsum("st,btjn->bsjn", projection, padded)
    np.testing.assert_allclose(out, expect, atol=1e-5)


def test_gradients_reach_every_parameter():
    torch.manual_seed(0)          # from a fixed start: not whatever the tests before it left in the generator
    net = ContactNet(ContactNetConfig.lite())
    pose, points, past, maps = inputs(2, 128)
    contact_loss(net(pose, points, past), maps).backward()
    missing = [name for name, p in net.named_parameters()
               if p.grad is None or not p.grad.abs().sum() > 0]
    assert missing == []


def test_lite_net_overfits_one_tiny_batch():
    torch.manual_seed(0)
    net = ContactNet(ContactNetConfig.lite())
    # walking away at 1 m/s: the future maps fade, far from "the last past frame repeated"
    pose, points, past, maps = inputs(1, 64, motion=(3.0, 0.0, 0.0))
    # the target within the span of the L = 20 coefficients, so a perfect fit exists
    target = (net.idct_l @ (net.dct_l @ maps.reshape(1, 90, -1))).reshape(maps.shape)
    no_change = (net.idct_l @ net.input_coefficients(past).reshape(1, 20, -1)).reshape(maps.shape)
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    losses = []
    for _ in range(70):
        loss = contact_loss(net(pose, points, past), target)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0] / 100
    assert losses[-1] < contact_loss(no_change, target).item() / 10   # a fit, not just residual 0


def test_contact_loss_is_the_mean_squared_error_over_frames_joints_points_and_batch():
    rng = np.random.default_rng(0)
    pred = rng.normal(size=(2, 4, 3, 5))
    target = rng.normal(size=(2, 4, 3, 5))
    total = 0.0
    for idx in np.ndindex(pred.shape):
        total += (pred[idx] - target[idx]) ** 2
    got = contact_loss(torch.from_numpy(pred), torch.from_numpy(target)).item()
    assert got == pytest.approx(total / pred.size)


@pytest.mark.parametrize("config", [ContactNetConfig.lite(), ContactNetConfig.paper(21)])
def test_config_round_trips_through_json(config):
    restored = ContactNetConfig.from_dict(json.loads(json.dumps(config.to_dict())))
    assert restored == config
    assert isinstance(restored.sa_blocks[0][1][3], tuple)


def test_config_from_dict_rejects_unknown_keys():
    with pytest.raises(ValueError, match="unknown ContactNetConfig keys"):
        ContactNetConfig.from_dict({**ContactNetConfig().to_dict(), "dct": 20})


def test_forward_rejects_maps_of_the_wrong_shape():
    net = ContactNet(ContactNetConfig.lite())
    pose, points, past, _ = inputs(1, 64)
    with pytest.raises(ValueError, match="past_maps"):
        net(pose, points, past[:, :, :21])


def test_future_only_decoding_equals_the_future_part_of_all_frames():
    torch.manual_seed(0)
    net = ContactNet(ContactNetConfig.lite(num_joints=22)).eval()
    pose, points, past_maps = torch.randn(1, 30, 66), torch.rand(1, 300, 3), torch.rand(1, 30, 22, 300)
    with torch.no_grad():
        full = net(pose, points, past_maps)
        fut = net(pose, points, past_maps, future_only=True)
    assert fut.shape == (1, 60, 22, 300)
    assert torch.allclose(fut, full[:, 30:], atol=1e-5)


def test_the_peak_term_scores_each_joints_largest_value_per_frame():
    target = torch.zeros(1, 2, 3, 4)
    target[0, :, 0, 1] = 1.0                       # joint 0 touches point 1 at both frames
    flat = torch.full_like(target, 0.25)           # a flattened guess: same mean error, no peak
    plain = contact_loss(flat, target).item()
    assert contact_loss(flat, target, peak_weight=0.0).item() == plain
    # peaks: joint 0 predicted 0.25 instead of 1 (error 0.75), joints 1-2 0.25 instead of 0
    expected = plain + 2.0 * (0.75 ** 2 + 2 * 0.25 ** 2) / 3
    assert contact_loss(flat, target, peak_weight=2.0).item() == pytest.approx(expected)


def test_the_true_point_peak_term_scores_the_value_at_the_true_contact_point():
    target = torch.zeros(1, 1, 2, 4)
    target[0, 0, 0, 1] = 1.0                       # joint 0 touches point 1
    wrong = torch.zeros_like(target)
    wrong[0, 0, 0, 3] = 1.0                        # a peak as high, at the wrong point
    plain = contact_loss(wrong, target).item()
    assert contact_loss(wrong, target, peak_weight=1.0).item() == pytest.approx(plain)         # max: no cost
    # at the true point 0 instead of 1 for joint 0; joint 1's map is all zeros, its first point scored
    assert contact_loss(wrong, target, 1.0, peak_at="true").item() == pytest.approx(plain + 1.0 / 2)
    with pytest.raises(ValueError, match="peak_at"):
        contact_loss(wrong, target, 1.0, peak_at="mean")


def test_the_facing_frame_makes_the_maps_independent_of_the_window_heading():
    """Turned to the character's facing, stage 1 gives the same maps whichever way the window faces."""
    from model.layers import turn_points
    from model.skeleton import to_model_pose

    torch.manual_seed(0)
    cfg = ContactNetConfig.lite()
    cfg.canonical = True
    net = ContactNet(cfg).eval()
    torch.nn.init.normal_(net.out_mlp[-1].weight, std=0.1)          # a residual that depends on its input
    g = torch.Generator().manual_seed(1)
    joints = torch.randn(2, 30, 22, 3, generator=g) * 0.4
    points = torch.randn(2, 300, 3, generator=g)
    maps = torch.rand(2, 30, 22, 300, generator=g)
    a = net(to_model_pose(joints, 0), points, maps)
    yaw = torch.tensor([0.7, -2.1])
    c, s = torch.cos(yaw), torch.sin(yaw)
    z, o = torch.zeros(2), torch.ones(2)
    turn = torch.stack([torch.stack([c, -s, z], -1), torch.stack([s, c, z], -1), torch.stack([z, z, o], -1)], 1)
    b = net(to_model_pose(turn_points(joints.reshape(2, -1, 3), turn).reshape(joints.shape), 0),
            turn_points(points, turn), maps)
    assert torch.allclose(a, b, atol=1e-4)
    cfg.canonical = False
    world = ContactNet(cfg).eval()
    world.load_state_dict(net.state_dict())
    c = world(to_model_pose(turn_points(joints.reshape(2, -1, 3), turn).reshape(joints.shape), 0),
              turn_points(points, turn), maps)
    assert (world(to_model_pose(joints, 0), points, maps) - c).abs().max() > 100 * (a - b).abs().max()
