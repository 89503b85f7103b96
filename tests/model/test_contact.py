import json
import math
import subprocess
import sys

import torch

from model.contact import ContactSpec, contact_maps, contact_points, contact_threshold, nearest_contact_points


def test_threshold_for_30_cm_is_the_papers_epsilon():
    assert abs(contact_threshold(0.3, 0.2) - 0.32465) < 1e-5


def test_contact_maps_follow_equation_1():
    g = torch.Generator().manual_seed(0)
    joints = torch.rand(2, 5, 3, 3, generator=g)
    points = torch.rand(2, 40, 3, generator=g)
    maps = contact_maps(joints, points, sigma=0.2, chunk_frames=2)
    assert maps.shape == (2, 5, 3, 40)
    b, t, j, n = 1, 4, 2, 17
    d2 = float(((joints[b, t, j] - points[b, n]) ** 2).sum())
    assert abs(float(maps[b, t, j, n]) - math.exp(-d2 / (2 * 0.2 ** 2))) < 1e-6


def test_far_points_have_exactly_zero_contact_not_denormals():
    maps = contact_maps(torch.zeros(1, 1, 1, 3), torch.tensor([[[10.0, 0, 0]]]), sigma=0.2)
    assert float(maps) < 1e-34


def test_contact_points_take_the_argmax_point_and_flag_above_epsilon():
    points = torch.tensor([[[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]]])
    maps = torch.tensor([[[[0.1, 0.9, 0.2], [0.1, 0.2, 0.3]]]])       # [1, 1, 2, 3]
    cp = contact_points(maps, points, eps=0.32)
    assert cp[0, 0, 0].tolist() == [1.0, 0.0, 0.0, 1.0]
    assert cp[0, 0, 1].tolist() == [0.0, 0.0, 0.0, 0.0]            # 0.3 < eps: no contact


def test_nearest_contact_points_agree_with_argmax_of_exact_maps():
    g = torch.Generator().manual_seed(1)
    joints = torch.rand(2, 6, 4, 3, generator=g) * 2
    points = torch.rand(2, 300, 3, generator=g) * 2
    exact = contact_points(contact_maps(joints, points, 0.2), points, contact_threshold(0.3, 0.2))
    near = nearest_contact_points(joints, points, 0.3, chunk_frames=4)
    assert torch.allclose(exact, near)
    assert 0 < float(near[..., 3].mean()) < 1


def test_contact_maps_for_20000_points_90_frames_batch_8_stay_under_2_gb():
    code = (
        "import resource, torch, json\n"
        "from model.contact import contact_maps\n"
        "torch.set_num_threads(2)\n"
        "before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "m = contact_maps(torch.rand(8, 90, 22, 3), torch.rand(8, 20000, 3), 0.2)\n"
        "after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "print(json.dumps({'peak_mb': (after - before) / 1024, 'numel': m.numel()}))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=str(__import__("pathlib").Path(__file__).resolve().parents[2]))
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["numel"] == 8 * 90 * 22 * 20000
    assert res["peak_mb"] < 2048, res


def test_the_contact_spec_defaults_are_the_papers_and_give_its_epsilon():
    spec = ContactSpec()
    assert (spec.sigma, spec.radius, spec.contact_distance) == (0.2, 2.5, 0.3)
    assert spec.eps == contact_threshold(0.3, 0.2)
