import numpy as np
import pytest
import torch

from model.checkpoint import CheckpointError, CheckpointMeta, save_checkpoint
from model.contact_net import ContactNet, ContactNetConfig
from model.forecaster import Forecaster, pick_device
from model.motion_net import MotionNet, MotionNetConfig
from model.skeleton import SMPLX22, bone_lengths

N = 600


@pytest.fixture(scope="module")
def nets():
    torch.manual_seed(0)
    return ContactNet(ContactNetConfig.lite()).eval(), MotionNet(MotionNetConfig.lite()).eval()


def _meta(cfg, stage="motion", **kw):
    return CheckpointMeta(stage=stage, config=cfg.to_dict(), skeleton="smplx22", num_points=N, **kw)


@pytest.fixture(scope="module")
def forecaster(nets):
    return Forecaster(nets[0], nets[1], _meta(nets[1].config), device="cpu")


def _inputs(seed=0, n=N):
    g = np.random.default_rng(seed)
    rest = g.normal(size=(22, 3)).astype(np.float32) * 0.3 + np.array([0, 0, 1], np.float32)
    past = rest[None] + np.arange(30, dtype=np.float32)[:, None, None] * np.array([0.03, 0.01, 0], np.float32)
    pts = g.uniform(-1.5, 1.5, size=(n, 3)).astype(np.float32) + past[-1, 0]
    pts[:, 2] = g.uniform(0, 0.1, size=n)                       # a floor-like layer
    return past, pts


def test_forecast_returns_world_space_arrays_of_the_documented_shapes(forecaster):
    past, pts = _inputs()
    out = forecaster.forecast(past, pts)
    assert out.joints.shape == (60, 22, 3)
    assert out.contact_maps.shape == (60, 22, N)
    assert out.contact_points.shape == (60, 22, 4)
    assert set(out.timings) == {"contact_maps", "contact_net", "motion_net"}
    flags = out.contact_points[..., 3]
    assert set(np.unique(flags)) <= {0.0, 1.0}
    # a flagged contact point is one of the scene points
    t, j = np.argwhere(flags == 1)[0] if flags.any() else (None, None)
    if t is not None:
        assert np.min(np.linalg.norm(pts - out.contact_points[t, j, :3], axis=1)) < 1e-5


def test_moving_the_whole_world_moves_the_forecast_with_it(forecaster):
    past, pts = _inputs()
    shift = np.array([5.0, -3.0, 0.25], np.float32)
    a = forecaster.forecast(past, pts)
    b = forecaster.forecast(past + shift, pts + shift)
    assert np.allclose(b.joints, a.joints + shift, atol=1e-4)
    assert np.allclose(b.contact_maps, a.contact_maps, atol=1e-5)
    fl = a.contact_points[..., 3:]
    assert np.allclose(b.contact_points[..., :3], a.contact_points[..., :3] + shift * fl, atol=1e-4)


def test_the_same_inputs_give_the_same_forecast(forecaster):
    past, pts = _inputs()
    a, b = forecaster.forecast(past, pts), forecaster.forecast(past, pts)
    assert np.array_equal(a.joints, b.joints) and np.array_equal(a.contact_maps, b.contact_maps)


def test_a_batch_gives_the_same_forecasts_as_one_at_a_time(forecaster):
    (p0, s0), (p1, s1) = _inputs(0), _inputs(1)
    batch = forecaster.forecast_batch(np.stack([p0, p1]), np.stack([s0, s1]))
    for i, (p, s) in enumerate(((p0, s0), (p1, s1))):
        one = forecaster.forecast(p, s)
        assert np.allclose(batch.joints[i], one.joints, atol=1e-4)
        assert np.allclose(batch.contact_maps[i], one.contact_maps, atol=1e-4)


def test_an_empty_neighbourhood_forecasts_without_contacts_and_says_so(forecaster):
    past, _ = _inputs()
    out = forecaster.forecast(past, np.zeros((0, 3), np.float32))
    assert out.joints.shape == (60, 22, 3) and np.isfinite(out.joints).all()
    assert out.contact_maps.shape == (60, 22, 0)
    assert not out.contact_points.any()
    assert any("without contacts" in w for w in out.warnings)


def test_fewer_points_than_trained_are_topped_up_and_maps_cover_the_given_points(forecaster):
    past, pts = _inputs(n=50)
    out = forecaster.forecast(past, pts)
    assert out.contact_maps.shape == (60, 22, 50)


def test_ground_truth_contacts_replace_stage_one(forecaster):
    past, pts = _inputs()
    gt = np.zeros((60, 22, 4), np.float32)
    gt[:, 7] = np.append(pts[0], 1.0)
    a = forecaster.forecast(past, pts, future_contacts=gt)
    assert np.allclose(a.contact_points, gt)
    b = forecaster.forecast(past, pts, future_contacts=np.zeros_like(gt))
    assert not np.allclose(a.joints, b.joints)


def test_bad_inputs_are_clear_errors(forecaster):
    past, pts = _inputs()
    bad = past.copy()
    bad[3, 4, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        forecaster.forecast(bad, pts)
    with pytest.raises(ValueError, match=r"\[B, 30, 22, 3\]"):
        forecaster.forecast(past[:20], pts)
    with pytest.raises(ValueError, match="22, 3"):
        forecaster.forecast(past[:, :21], pts)


def test_checkpoint_files_load_into_an_equal_forecaster(tmp_path, nets, forecaster):
    c, m = tmp_path / "c.safetensors", tmp_path / "m.safetensors"
    save_checkpoint(c, nets[0].state_dict(), _meta(nets[0].config, stage="contact"))
    save_checkpoint(m, nets[1].state_dict(), _meta(nets[1].config))
    f = Forecaster.from_files(c, m, device="cpu")
    past, pts = _inputs()
    assert np.allclose(f.forecast(past, pts).joints, forecaster.forecast(past, pts).joints, atol=1e-6)


def test_checkpoints_of_different_windows_are_refused(tmp_path, nets):
    c, m = tmp_path / "c.safetensors", tmp_path / "m.safetensors"
    save_checkpoint(c, nets[0].state_dict(), _meta(nets[0].config, stage="contact", sigma=0.1))
    save_checkpoint(m, nets[1].state_dict(), _meta(nets[1].config))
    with pytest.raises(CheckpointError, match="sigma"):
        Forecaster.from_files(c, m, device="cpu")


def test_missing_weights_say_how_to_get_them(tmp_path):
    with pytest.raises(CheckpointError, match="no such file"):
        Forecaster.from_files(tmp_path / "c.safetensors", tmp_path / "m.safetensors")


def test_the_ablation_runs_without_a_contact_network(nets):
    m = MotionNet(MotionNetConfig(use_contact=False)).eval()
    f = Forecaster(None, m, _meta(m.config), device="cpu")
    past, pts = _inputs()
    out = f.forecast(past, pts)
    assert out.joints.shape == (60, 22, 3) and not out.contact_points.any()


def test_device_choice_is_checked():
    assert pick_device("cpu").type == "cpu"
    assert pick_device("auto").type in ("cpu", "cuda", "mps")
    with pytest.raises(ValueError, match="unknown device"):
        pick_device("tpu")


def test_the_forecast_keeps_the_characters_bone_lengths_and_the_networks_directions(nets):
    past, pts = _inputs()
    kept = Forecaster(nets[0], nets[1], _meta(nets[1].config), device="cpu").forecast(past, pts).joints
    raw = Forecaster(nets[0], nets[1], _meta(nets[1].config), device="cpu", keep_lengths=False)
    raw = raw.forecast(past, pts).joints
    want = np.median(bone_lengths(past, SMPLX22), axis=0)
    assert np.allclose(bone_lengths(kept, SMPLX22), want[None], atol=1e-5)
    assert not np.allclose(bone_lengths(raw, SMPLX22), want[None], atol=1e-3)      # a random network bends them
    p, c = np.array(SMPLX22.bones).T
    d_raw, d_kept = raw[:, c] - raw[:, p], kept[:, c] - kept[:, p]
    cos = (d_raw * d_kept).sum(-1) / np.linalg.norm(d_raw, axis=-1) / np.linalg.norm(d_kept, axis=-1)
    assert np.allclose(cos, 1.0, atol=1e-5) and np.allclose(kept[:, 0], raw[:, 0], atol=1e-6)


@pytest.mark.parametrize("stage", ["contact", "motion"])
def test_weights_full_of_nan_are_refused_naming_their_file(tmp_path, nets, stage):
    """Before: NaN contact weights gave a "successful" forecast with NaN contact maps, without a word."""
    c, m = tmp_path / "c.safetensors", tmp_path / "m.safetensors"
    states = {"contact": nets[0].state_dict(), "motion": nets[1].state_dict()}
    states[stage] = {k: torch.full_like(v, float("nan")) if v.is_floating_point() else v
                     for k, v in states[stage].items()}
    save_checkpoint(c, states["contact"], _meta(nets[0].config, stage="contact"))
    save_checkpoint(m, states["motion"], _meta(nets[1].config))
    f = Forecaster.from_files(c, m, device="cpu")
    past, pts = _inputs()
    with pytest.raises(ValueError, match=rf"the {stage} network \(.*{'c' if stage == 'contact' else 'm'}"
                                         rf"\.safetensors\) gave NaN or infinite values"):
        f.forecast(past, pts)


def test_a_body_seen_standing_keeps_its_place_and_a_walker_its_path():
    from model.forecaster import STILL_SPEED, with_still_path
    root, fps = SMPLX22.root, 30.0
    rng = np.random.default_rng(2)
    body = rng.normal(0, 0.3, size=(22, 3))
    frames = np.arange(30)[:, None, None]
    speeds = np.array([0.0, 0.5 * STILL_SPEED, 2.0 * STILL_SPEED])            # m/s along +x in the past
    past = np.stack([body[None] + frames * np.array([v / fps, 0, 0]) for v in speeds])    # [3, 30, 22, 3]
    walk = past[:, -1:] + (np.arange(1, 61)[:, None, None] * np.array([1.2 / fps, 0.3 / fps, -0.001]))[None]
    out = with_still_path(walk, past, root, fps, STILL_SPEED)
    moved, went = out[:, :, root] - past[:, -1:, root], walk[:, :, root] - past[:, -1:, root]
    assert np.allclose(moved[0, :, :2], 0) and np.allclose(moved[0, :, 2], went[0, :, 2])   # in place, same height
    assert np.allclose(moved[1], went[1] * (0.5, 0.5, 1.0))                               # half the way
    assert np.array_equal(out[2], walk[2])                                                # a walker: its own path
    assert np.allclose(out - out[:, :, root:root + 1], walk - walk[:, :, root:root + 1])   # the pose as it was


def test_the_pose_gain_grows_with_the_speed_seen():
    from model.forecaster import POSE_SPEED, finish_forecast
    root, fps = SMPLX22.root, 30.0
    rng = np.random.default_rng(4)
    body = rng.normal(0, 0.3, size=(22, 3))
    frames = np.arange(30)[:, None, None]
    speeds = np.array([0.0, 0.5 * POSE_SPEED, 2.0 * POSE_SPEED])
    past = np.stack([body[None] + frames * np.array([v / fps, 0, 0]) for v in speeds])
    net = past[:, -1:] + rng.normal(0, 0.05, size=(3, 60, 22, 3))                 # the network's other poses
    out = finish_forecast(net, past, SMPLX22, 0.5, keep_lengths=False, fps=fps, pose_speed=POSE_SPEED)
    local = lambda x: x - x[..., root:root + 1, :]                                # noqa: E731
    held = local(past[:, -1])[:, None]
    assert np.allclose(local(out[0]), held[0])                                    # standing: the pose held
    assert np.allclose(local(out[1]), held[1] + 0.5 * (local(net[1]) - held[1]))  # half the way
    assert np.allclose(out[2], net[2])                                            # fast: the network's own
    assert np.allclose(out[..., root, :2], net[..., root, :2])                    # the path over the ground
    assert np.allclose(out[0, :, root, 2], past[0, -1, root, 2])                  # a pose held keeps its height


def test_a_mirrored_body_is_forecast_mirrored(nets):
    """With `mirror` the motion forecast is the mean of the network's forecasts of the body and of its mirror
    image, so a body mirrored (left and right swapped, y -> -y) gets the forecast mirrored; a network alone
    does not forecast so (the test fails without it)."""
    from model.skeleton import mirror_contacts, mirror_joints
    past, pts = _inputs(3)
    given = np.zeros((60, 22, 4), np.float32)
    given[:, SMPLX22.index("left_wrist")] = np.append(pts[5], 1.0)              # one hand on a point
    flip = np.array([1.0, -1.0, 1.0], np.float32)
    errors = {}
    for mirror in (True, False):
        model = Forecaster(nets[0], nets[1], _meta(nets[1].config), device="cpu", mirror=mirror)
        seen = model.forecast(past, pts, future_contacts=given).joints
        mirrored = model.forecast(mirror_joints(past, SMPLX22), pts * flip,
                                  future_contacts=mirror_contacts(given, SMPLX22)).joints
        errors[mirror] = np.abs(mirror_joints(mirrored, SMPLX22) - seen).max()
    assert errors[True] < 1e-5 and errors[False] > 1e-3
