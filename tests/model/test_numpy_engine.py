"""The forecast on the numpy engine is the forecast on PyTorch, needs no PyTorch at all, and is the default."""
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from blender_env import REPO_ROOT
from model.forecaster import Forecaster, pick_backend

from .engine.conftest import demo_inputs, walking_past, write_random_checkpoints


def world_inputs(kind: str):
    """(past joints [30, 22, 3], scene points [N, 3]) in world space, far from the origin."""
    if kind == "demo":
        past, pts = demo_inputs()
    else:
        past = walking_past(3)
        pts = np.random.default_rng(4).uniform(-2.0, 2.0, size=(2048, 3)).astype(np.float32) + past[-1, 0]
        past, pts = past - past[-1, 0], pts - past[-1, 0]
    shift = np.array([12.0, -7.5, 0.25])
    return past + shift, pts + shift


@pytest.fixture(scope="module", params=["shipped", "random_bn"])
def forecasters(request, tmp_path_factory):
    pytest.importorskip("torch")
    paths = (None, None) if request.param == "shipped" else write_random_checkpoints(tmp_path_factory.mktemp("w"))[:2]
    return Forecaster.from_files(*paths, backend="numpy"), Forecaster.from_files(*paths, backend="torch")


@pytest.mark.parametrize("kind", ["random", "demo"])
def test_the_numpy_forecast_is_the_torch_forecast(forecasters, kind):
    np_f, t_f = forecasters
    assert (np_f.backend, t_f.backend) == ("numpy", "torch")
    past, pts = world_inputs(kind)
    a, b = np_f.forecast(past, pts), t_f.forecast(past, pts)
    assert np.abs(a.contact_maps - b.contact_maps).max() < 1e-4
    same = a.contact_maps.argmax(-1) == b.contact_maps.argmax(-1)           # [T, J] contact point indices
    assert same.mean() >= 0.999
    assert np.abs(a.contact_points[same] - b.contact_points[same]).max() < 1e-4
    assert np.abs(a.joints - b.joints).max() < 1e-4
    assert a.contact_points[..., 3].any()                                  # contacts were compared, not zeros
    assert set(a.timings) == set(b.timings) == {"contact_maps", "contact_net", "motion_net"}


def test_ground_truth_contacts_and_the_ablation_run_on_numpy(forecasters):
    np_f, t_f = forecasters
    past, pts = world_inputs("random")
    gt = np.zeros((60, 22, 4))
    gt[:, 7] = np.append(pts[0], 1.0)
    a, b = np_f.forecast(past, pts, future_contacts=gt), t_f.forecast(past, pts, future_contacts=gt)
    assert np.abs(a.joints - b.joints).max() < 1e-4
    nocontact = REPO_ROOT / "model" / "weights" / "motion_nocontact_lite.safetensors"
    ablation = [Forecaster.from_files(None, nocontact, backend=k).forecast(past, pts).joints
                for k in ("numpy", "torch")]
    assert np.abs(ablation[0] - ablation[1]).max() < 1e-4


def test_auto_is_numpy_unless_a_gpu_is_named():
    assert pick_backend("auto", "auto") == "numpy"
    assert pick_backend("auto", "cpu") == "numpy"
    assert pick_backend("auto", "cuda") == "torch" and pick_backend("auto", "mps") == "torch"
    assert pick_backend("torch", "cpu") == "torch"
    with pytest.raises(ValueError, match="numpy backend, which runs on the CPU"):
        pick_backend("numpy", "cuda")
    with pytest.raises(ValueError, match="unknown backend 'jax'"):
        pick_backend("jax")
    assert Forecaster.from_files().backend == "numpy"


BLOCK_TORCH = textwrap.dedent("""
    import sys

    class NoTorch:
        def find_spec(self, name, path=None, target=None):
            if name == "torch" or name.startswith("torch."):
                raise ImportError("torch is blocked in this test")
    sys.meta_path.insert(0, NoTorch())
""")


def run_without_torch(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", BLOCK_TORCH + textwrap.dedent(code)], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=300)


def test_a_whole_forecast_runs_where_torch_cannot_be_imported():
    out = run_without_torch("""
        import numpy as np
        try:
            import torch
        except ImportError:
            pass
        else:
            raise SystemExit("torch was imported")
        from model.forecaster import Forecaster
        f = Forecaster.from_files()
        g = np.random.default_rng(0)
        past = np.cumsum(g.normal(size=(30, 22, 3)) * 0.01, axis=0) + np.array([3.0, 1.0, 1.0])
        out = f.forecast(past, g.uniform(-2, 2, size=(2048, 3)) + past[-1, 0])
        f.use_threads(1)
        again = Forecaster.from_files(None, "model/weights/motion_nocontact_lite.safetensors").forecast(past, past[0])
        assert f.backend == "numpy" and out.joints.shape == (60, 22, 3) and np.isfinite(out.joints).all()
        assert out.contact_maps.shape == (60, 22, 2048) and again.joints.shape == (60, 22, 3)
        assert "torch" not in sys.modules
        print("forecast without torch", out.timings)
    """)
    assert out.returncode == 0, out.stderr
    assert "forecast without torch" in out.stdout


def test_asking_for_torch_where_it_cannot_be_imported_says_so():
    out = run_without_torch("""
        from model.forecaster import Forecaster
        Forecaster.from_files(backend="torch")
    """)
    assert out.returncode != 0 and "PyTorch was asked for (backend torch), but it is not installed" in out.stderr


def test_importing_the_model_api_does_not_import_torch():
    out = subprocess.run([sys.executable, "-c", "import sys, model.forecaster, model.engine, model.configs, "
                          "model.checkpoint, model.dct, model.skeleton; print('torch' in sys.modules)"],
                         cwd=REPO_ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
