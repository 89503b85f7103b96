"""Stage 2 in numpy gives torch's future poses and root path: the shipped motion network and its
w/o-contact ablation, and `lite` ones with random batch norms."""
import numpy as np
import pytest

from model.checkpoint import WEIGHTS_DIR
from model.forecaster import read_network

from .conftest import model_pose, walking_past

torch = pytest.importorskip("torch")


def contacts_of(past: np.ndarray, seed: int) -> np.ndarray:
    """[1, 60, 22, 4] contact points near the joints' path, about a third of them flagged."""
    g = np.random.default_rng(seed)
    flag = (g.random((60, 22, 1)) < 0.3).astype(np.float32)
    q = past[-1][None] + g.normal(size=(60, 22, 3)).astype(np.float32) * 0.2 + np.float32(0.5)
    return np.concatenate([q * flag, flag], -1)[None]


@pytest.fixture(params=["shipped", "shipped_ablation", "random_bn", "random_bn_ablation"])
def motion_nets(request, random_checkpoints):
    path = {"shipped": WEIGHTS_DIR / "motion_lite.safetensors",
            "shipped_ablation": WEIGHTS_DIR / "motion_nocontact_lite.safetensors",
            "random_bn": random_checkpoints[1], "random_bn_ablation": random_checkpoints[2]}[request.param]
    return read_network(path, "motion", None, "numpy")[0], read_network(path, "motion", None, "torch")[0]


@pytest.mark.parametrize("seed", [0, 1])
def test_stage_two_gives_torchs_poses_and_root_path(motion_nets, seed):
    np_net, t_net = motion_nets
    past = walking_past(seed)
    past = past - past[-1, 0]
    pose, cont = model_pose(past), contacts_of(past, seed)
    y, root = np_net(pose, cont)
    with torch.inference_mode():
        ty, troot = t_net(torch.from_numpy(pose), torch.from_numpy(cont) if t_net.config.use_contact else None)
    assert y.shape == (1, 60, 66) and root.shape == (1, 90, 3)
    assert np.abs(y - ty.numpy()).max() < 1e-4
    assert np.abs(root - troot.numpy()).max() < 1e-4
    assert np.abs(y - pose[:, -1:]).max() > 0.01               # the network moved the character


def test_the_contacts_reach_the_motion(motion_nets):
    np_net, _ = motion_nets
    past = walking_past(0)
    past = past - past[-1, 0]
    pose = model_pose(past)
    a, b = np_net(pose, contacts_of(past, 0))[0], np_net(pose, contacts_of(past, 1))[0]
    assert np.array_equal(a, b) != np_net.config.use_contact


def test_a_contact_network_without_contacts_is_a_clear_error(random_checkpoints):
    np_net = read_network(random_checkpoints[1], "motion", None, "numpy")[0]
    with pytest.raises(ValueError, match="built with contacts"):
        np_net(model_pose(walking_past(0)), None)
