"""Stage 1 in numpy gives torch's contact maps: on the shipped weights and on `lite` weights with random
batch norms, on random points and on the demo room; its input, its output, and the contact points."""
import numpy as np
import pytest

from model import engine
from model.checkpoint import CheckpointError
from model.configs import ContactNetConfig
from model.contact import ContactSpec
from model.forecaster import Forecaster, read_network

from .conftest import model_pose

torch = pytest.importorskip("torch")
from model.contact import contact_maps as torch_contact_maps  # noqa: E402
from model.contact import contact_points as torch_contact_points  # noqa: E402

SIGMA, EPS = ContactSpec().sigma, ContactSpec().eps


@pytest.fixture(params=["shipped", "random_bn"])
def contact_nets(request, shipped_checkpoints, random_checkpoints):
    path = shipped_checkpoints[0] if request.param == "shipped" else random_checkpoints[0]
    return read_network(path, "contact", None, "numpy")[0], read_network(path, "contact", None, "torch")[0]


def torch_maps(net, past, pts):
    with torch.inference_mode():
        maps = torch_contact_maps(torch.from_numpy(past[None]), torch.from_numpy(pts[None]), SIGMA)
        return maps, net(torch.from_numpy(model_pose(past)), torch.from_numpy(pts[None]), maps, future_only=True)


def test_the_past_maps_and_their_dct_are_torchs(contact_nets, scene):
    np_net, t_net = contact_nets
    past, pts = scene
    maps, _ = torch_maps(t_net, past, pts)
    assert np.abs(engine.contact.contact_maps(past[None], pts[None], SIGMA) - maps.numpy()).max() < 1e-4
    got = engine.past_coefficients(past, pts, SIGMA, np_net.dct_past)
    assert np.abs(got - t_net.input_coefficients(maps)[0].numpy()).max() < 1e-4


def test_stage_one_gives_torchs_maps_from_the_same_input(contact_nets, scene):
    np_net, t_net = contact_nets
    past, pts = scene
    maps, want = torch_maps(t_net, past, pts)
    got = np_net(model_pose(past), pts[None], maps.numpy(), future_only=True)
    assert got.shape == (1, 60, 22, len(pts))
    assert np.abs(got - want.numpy()).max() < 1e-4
    assert np.abs(want.numpy()).max() > 0.1                   # not a comparison of zeros


def test_stage_one_from_the_past_joints_and_its_contact_points_are_torchs(contact_nets, scene):
    np_net, t_net = contact_nets
    past, pts = scene
    _, want = torch_maps(t_net, past, pts)
    coeffs = engine.past_coefficients(past, pts, SIGMA, np_net.dct_past)[None]
    got = np_net.from_coefficients(model_pose(past), pts[None], coeffs, future_only=True)
    assert np.abs(got - want.numpy()).max() < 1e-4
    ours = engine.contact_points(got, pts[None], EPS)[0]
    theirs = torch_contact_points(want, torch.from_numpy(pts[None]), EPS)[0].numpy()
    same = got[0].argmax(-1) == want[0].numpy().argmax(-1)                 # [T, J] contact point indices
    assert same.mean() >= 0.999
    assert np.abs(ours[same] - theirs[same]).max() < 1e-4


def test_the_facing_frame_turn_is_torchs(tmp_path, scene):
    from .conftest import write_random_checkpoints
    path = write_random_checkpoints(tmp_path, canonical_contact=True, seed=7)[0]
    np_net, t_net = read_network(path, "contact", None, "numpy")[0], read_network(path, "contact", None, "torch")[0]
    assert np_net.config.canonical
    past, pts = scene
    maps, want = torch_maps(t_net, past, pts)
    assert np.abs(np_net(model_pose(past), pts[None], maps.numpy(), True) - want.numpy()).max() < 1e-4


def test_a_batch_is_each_sample_on_its_own(contact_nets, random_scene, demo_scene):
    np_net, _ = contact_nets
    pasts = np.stack([random_scene[0], demo_scene[0]])
    pts = np.stack([random_scene[1], demo_scene[1]])
    maps = engine.contact.contact_maps(pasts, pts, SIGMA)
    both = np_net(np.concatenate([model_pose(p) for p in pasts]), pts, maps, future_only=True)
    for i in range(2):
        alone = np_net(model_pose(pasts[i]), pts[i:i + 1], maps[i:i + 1], True)[0]
        assert np.abs(both[i] - alone).max() < 1e-6          # the pose GRU's products differ in the last bit


def test_the_paper_network_is_left_to_pytorch_in_a_sentence():
    with pytest.raises(CheckpointError, match=r"paper.*PyTorch only"):
        engine.ContactNet(ContactNetConfig.paper(), {}, "paper.safetensors")
    assert engine.numpy_problem(ContactNetConfig.lite()) == ""


def test_a_paper_checkpoint_runs_on_torch_under_auto_and_is_refused_by_numpy(tmp_path, shipped_checkpoints):
    from model.checkpoint import CheckpointMeta, save_checkpoint
    from model.contact_net import ContactNet
    net = ContactNet(ContactNetConfig.paper())
    path = tmp_path / "paper.safetensors"
    save_checkpoint(path, net.state_dict(), CheckpointMeta(stage="contact", config=net.config.to_dict(),
                                                           skeleton="smplx22", num_points=2048))
    assert Forecaster.from_files(path, shipped_checkpoints[1], device="cpu").backend == "torch"
    with pytest.raises(CheckpointError, match=r"paper\.safetensors.*PyTorch only"):
        Forecaster.from_files(path, shipped_checkpoints[1], backend="numpy")


def test_weights_that_do_not_fit_are_refused_naming_the_file(shipped_checkpoints):
    from model.checkpoint import read_arrays
    arrays, meta = read_arrays(shipped_checkpoints[0])
    arrays.pop("x_enc.bias")
    arrays["sa.0.mlp.0.weight"] = arrays["sa.0.mlp.0.weight"][:5]
    with pytest.raises(CheckpointError, match=r"c\.safetensors: does not fit its network: missing x_enc\.bias; "
                                              r"wrong shapes sa\.0\.mlp\.0\.weight"):
        engine.build_network(meta, arrays, "c.safetensors")


@pytest.mark.parametrize("config", ["contact", "motion", "ablation"])
def test_the_state_layout_is_torchs_state_dict(config):
    from model.configs import MotionNetConfig
    from model.contact_net import ContactNet
    from model.motion_net import MotionNet
    cfg = {"contact": ContactNetConfig.lite(), "motion": MotionNetConfig.lite(),
           "ablation": MotionNetConfig(use_contact=False)}[config]
    net = ContactNet(cfg) if config == "contact" else MotionNet(cfg)
    assert engine.state_layout(cfg) == {k: tuple(v.shape) for k, v in net.state_dict().items()}
