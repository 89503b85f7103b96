"""What the engine tests compare on: the shipped checkpoints, `lite` checkpoints whose batch norms are
randomised (so that a folding mistake shows), and scenes: random points and the demo room's surfaces."""
from __future__ import annotations

import numpy as np
import pytest

from model.checkpoint import DEFAULT_CONTACT_WEIGHTS, DEFAULT_MOTION_WEIGHTS, CheckpointMeta, save_checkpoint
from model.skeleton import to_model_pose

N = 2048


def randomise_batch_norms(net, seed: int) -> None:
    """Every BatchNorm's running mean and variance, weight and bias drawn far from their defaults. The
    variances span 1e-3..2 (where eps counts, small ones), the weights follow their square roots so
    that activations keep their size through the layers."""
    import torch

    g = torch.Generator().manual_seed(seed)
    for m in net.modules():
        if isinstance(m, (torch.nn.BatchNorm1d, torch.nn.BatchNorm2d, torch.nn.BatchNorm3d)):
            c = m.num_features
            var = torch.exp(torch.rand(c, generator=g) * float(np.log(2e3)) + float(np.log(1e-3)))
            m.running_var.copy_(var)
            m.running_mean.copy_(torch.randn(c, generator=g) * 0.3)
            m.weight.data.copy_(var.sqrt() * (1.0 + 0.5 * torch.randn(c, generator=g)))
            m.bias.data.copy_(torch.randn(c, generator=g) * 0.3)


def write_random_checkpoints(folder, canonical_contact: bool = False, seed: int = 0):
    """(contact, motion, ablation) `lite` checkpoints with random weights and random batch norms."""
    import torch

    from model.contact_net import ContactNet, ContactNetConfig
    from model.motion_net import MotionNet, MotionNetConfig

    torch.manual_seed(seed)
    ccfg = ContactNetConfig.lite()
    ccfg.canonical = canonical_contact
    nets = {"contact": ContactNet(ccfg), "motion": MotionNet(MotionNetConfig.lite()),
            "ablation": MotionNet(MotionNetConfig(use_contact=False, canonical=True))}
    paths = []
    for i, (name, net) in enumerate(nets.items()):
        randomise_batch_norms(net, seed + i)
        # the residual heads start near zero: scale them up so the networks' own outputs count
        for layer in ((net.out_mlp[-1],) if name == "contact" else (net.g_w4, net.out_mlp)):
            layer.weight.data.mul_(300.0)
        path = folder / f"{name}.safetensors"
        save_checkpoint(path, net.state_dict(), CheckpointMeta(stage="contact" if name == "contact" else "motion",
                                                               config=net.config.to_dict(), skeleton="smplx22",
                                                               num_points=N))
        paths.append(path)
    return tuple(paths)


@pytest.fixture(scope="session")
def random_checkpoints(tmp_path_factory):
    pytest.importorskip("torch")
    return write_random_checkpoints(tmp_path_factory.mktemp("random_bn"))


@pytest.fixture(scope="session")
def shipped_checkpoints():
    return DEFAULT_CONTACT_WEIGHTS, DEFAULT_MOTION_WEIGHTS


def walking_past(seed: int = 0) -> np.ndarray:
    """[30, 22, 3] a random rest pose walking along +x (world space, metres)."""
    g = np.random.default_rng(seed)
    rest = g.normal(size=(22, 3)).astype(np.float32) * 0.3 + np.array([0, 0, 1.0], np.float32)
    return rest[None] + np.arange(30, dtype=np.float32)[:, None, None] * np.array([0.04, 0.01, 0.0], np.float32)


@pytest.fixture(scope="session")
def random_scene():
    """(past joints [30, 22, 3], scene points [N, 3]) relative to the last observed root: random points."""
    past = walking_past(0)
    past = past - past[-1, 0]
    pts = np.random.default_rng(1).uniform(-2.0, 2.0, size=(N, 3)).astype(np.float32)
    return past, pts


@pytest.fixture(scope="session")
def demo_scene():
    return demo_inputs()


def demo_inputs():
    """(past joints, scene points) of the demo room (stairs, chair, table) before the walk's forecast
    frame, N surface points within 2.5 m of the root, relative to it."""
    from model.world.demo_world import demo_world
    from model.world.surfaces import sample_box_surfaces

    world = demo_world(0)
    f = world.forecast_frame
    root = world.joints[f, 0]
    points = sample_box_surfaces(world.scene, np.random.default_rng(0))
    near = points[np.linalg.norm(points - root, axis=1) < 2.5]
    near = near[np.random.default_rng(2).choice(len(near), N, replace=False)]
    return (world.joints[f - 29:f + 1] - root).astype(np.float32), (near - root).astype(np.float32)


@pytest.fixture(params=["random_scene", "demo_scene"])
def scene(request):
    return request.getfixturevalue(request.param)


def model_pose(past: np.ndarray) -> np.ndarray:
    """[1, 30, 66]: the networks' pose representation of one past."""
    return to_model_pose(past[None].astype(np.float32), 0)
