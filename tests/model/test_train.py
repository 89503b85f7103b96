"""Training runs end to end: checkpoints, logs, resume, and several processes matching one."""
import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from model.checkpoint import read_checkpoint
from model.data.mocap import floor_points
from model.data.sequence_io import MotionSequence, load_split, save_sequence
from model.motion_net import MotionNet, MotionNetConfig, motion_loss
from model.skeleton import to_model_pose
from model.world.synthetic import SyntheticConfig, generate_dataset

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("synthetic")
    generate_dataset(out, SyntheticConfig(sequences=2, test_every=1000, min_seconds=6, max_seconds=6),
                     workers=1, progress=False)
    return out


def _train(data, out, *extra, processes=1):
    args = ["-m", "model.train", "--data", str(data), "--out", str(out), "--no-progress",
            "--num-points", "256", *extra]
    launcher = [] if processes == 1 else ["-m", "torch.distributed.run", "--standalone",
                                          f"--nproc_per_node={processes}"]
    r = subprocess.run([sys.executable, *launcher, *args], cwd=REPO, capture_output=True, text=True,
                       timeout=600, env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    return r


def test_an_interrupted_run_resumes_where_it_stopped_and_ends_as_an_uninterrupted_one(data, tmp_path):
    common = ("--stage", "motion", "--epochs", "2", "--batch-size", "4", "--threads", "1")
    _train(data, tmp_path / "whole", *common)
    _, whole_meta = read_checkpoint(tmp_path / "whole" / "motion.safetensors")
    per_epoch = whole_meta.extra["steps"] // 2
    assert per_epoch >= 3 and whole_meta.extra["epoch"] == 1

    _train(data, tmp_path / "cut", *common, "--max-steps", str(per_epoch + 1))   # stops mid-epoch 2
    _, meta = read_checkpoint(tmp_path / "cut" / "motion.safetensors")
    assert meta.extra["epoch"] == 1 and meta.extra["steps"] == per_epoch + 1
    r = _train(data, tmp_path / "cut", *common, "--resume")
    assert f"resumed motion at epoch 2, batch 1 ({per_epoch + 1} steps)" in r.stdout

    whole, _ = read_checkpoint(tmp_path / "whole" / "motion.safetensors")
    resumed, meta = read_checkpoint(tmp_path / "cut" / "motion.safetensors")
    assert meta.extra["steps"] == 2 * per_epoch
    for name, w in whole.items():
        assert torch.allclose(resumed[name], w, atol=1e-5), name
    rows = list(csv.DictReader(open(tmp_path / "cut" / "motion_log.csv")))
    assert rows and all(float(r["loss"]) > 0 for r in rows)

    # a run is only continued with the settings it was started with
    r = subprocess.run([sys.executable, "-m", "model.train", "--data", str(data), "--out", str(tmp_path / "cut"),
                        "--no-progress", "--num-points", "256", *common[:-4], "--batch-size", "8", "--resume"],
                       cwd=REPO, capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert r.returncode != 0 and "--batch-size 4 -> 8" in r.stderr, r.stderr[-1000:]
    after, _ = read_checkpoint(tmp_path / "cut" / "motion.safetensors")
    assert all(torch.equal(after[k], resumed[k]) for k in resumed)


def test_the_contact_stage_trains_and_the_ablation_has_its_own_files(data, tmp_path):
    _train(data, tmp_path, "--stage", "contact", "--epochs", "1", "--batch-size", "2", "--max-steps", "2")
    _train(data, tmp_path, "--stage", "motion", "--no-contact", "--epochs", "1", "--batch-size", "4",
           "--max-steps", "2")
    _, cmeta = read_checkpoint(tmp_path / "contact.safetensors")
    _, mmeta = read_checkpoint(tmp_path / "motion_nocontact.safetensors")
    assert cmeta.stage == "contact" and mmeta.config["use_contact"] is False
    # make train's second step: stage 1 trained on from its checkpoint with the peak term
    _train(data, tmp_path / "peak", "--stage", "contact", "--facing", "--epochs", "1", "--batch-size", "2",
           "--max-steps", "1", "--init", str(tmp_path / "contact.safetensors"), "--peak-weight", "0.01",
           "--peak-at", "true", "--lr", "2e-4")
    _, pmeta = read_checkpoint(tmp_path / "peak" / "contact.safetensors")
    assert pmeta.stage == "contact" and pmeta.extra["steps"] == 1


def test_stage_two_fine_tunes_on_a_mix_of_true_and_stage_one_contacts(data, tmp_path):
    _train(data, tmp_path, "--stage", "contact", "--epochs", "1", "--batch-size", "2", "--max-steps", "2")
    _train(data, tmp_path, "--stage", "motion", "--epochs", "1", "--batch-size", "4", "--max-steps", "2")
    start, _ = read_checkpoint(tmp_path / "motion.safetensors")
    _train(data, tmp_path / "mix", "--stage", "motion", "--epochs", "1", "--batch-size", "4", "--max-steps", "3",
           "--contacts", "mix", "--contact-weights", str(tmp_path / "contact.safetensors"),
           "--init", str(tmp_path / "motion.safetensors"), "--lr", "1e-6")
    tuned, meta = read_checkpoint(tmp_path / "mix" / "motion.safetensors")
    assert meta.extra["steps"] == 3 and meta.config["use_contact"] is True
    # started from the given weights: a tiny learning rate moves them only a little (BatchNorm's
    # running statistics follow the batches whatever the learning rate)
    learned = [k for k in start if "running_" not in k and "num_batches" not in k]
    assert all(torch.allclose(tuned[k], start[k], atol=1e-4) for k in learned)
    assert any(not torch.equal(tuned[k], start[k]) for k in learned)
    r = subprocess.run([sys.executable, "-m", "model.train", "--data", str(data), "--out", str(tmp_path / "bad"),
                        "--stage", "motion", "--contacts", "mix", "--no-progress"], cwd=REPO, capture_output=True,
                       text=True, env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert r.returncode != 0 and "--contacts mix needs --contact-weights" in r.stderr


def test_stage_two_contact_points_are_found_once_and_read_by_the_run_after(data, tmp_path):
    _train(data, tmp_path, "--stage", "contact", "--epochs", "1", "--batch-size", "2", "--max-steps", "1")
    mix = ["--stage", "motion", "--epochs", "1", "--batch-size", "4", "--max-steps", "1", "--contacts", "mix",
           "--contact-weights", str(tmp_path / "contact.safetensors")]
    r = _train(data, tmp_path / "mix", *mix, "--prepare-only", "--threads", "2")
    assert (tmp_path / "mix" / "motion_windows.pt").exists() and not (tmp_path / "mix" / "motion.safetensors").exists()
    assert "training items ready" in r.stdout
    r = _train(data, tmp_path / "mix", *mix, "--threads", "1")
    assert "read from" in r.stdout and (tmp_path / "mix" / "motion.safetensors").exists()


def _parameters_the_loss_ignores() -> set[str]:
    """Biases of the layers just before a batch norm: it subtracts them again, so their gradient is
    rounding noise, which Adam's normalisation turns into steps of ±lr in any run."""
    torch.manual_seed(0)
    net = MotionNet(MotionNetConfig.lite()).double()
    joints = torch.randn(4, 90, 22, 3, dtype=torch.float64).cumsum(1) * 0.02
    cont = torch.rand(4, 60, 22, 4, dtype=torch.float64)
    y, root = net(to_model_pose(joints[:, :30], 0), cont)
    motion_loss(y, root, joints, cont, net.config)["loss"].backward()
    return {n for n, p in net.named_parameters() if float(p.grad.abs().max()) < 1e-12}


def test_two_gloo_processes_train_the_same_weights_as_one_process(data, tmp_path):
    common = ("--stage", "motion", "--epochs", "1", "--batch-size", "8", "--threads", "1")
    _train(data, tmp_path / "one", *common, "--max-steps", "3")
    _train(data, tmp_path / "two", *common, "--max-steps", "3", processes=2)
    _train(data, tmp_path / "short", *common, "--max-steps", "1")
    a, _ = read_checkpoint(tmp_path / "one" / "motion.safetensors")
    b, _ = read_checkpoint(tmp_path / "two" / "motion.safetensors")
    c, _ = read_checkpoint(tmp_path / "short" / "motion.safetensors")
    ignored = _parameters_the_loss_ignores()
    assert ignored and all(k.endswith(".bias") for k in ignored)
    # running means follow those biases; running variances do not, and are the global batch's
    # in both runs (per-process statistics would differ)
    keys = [k for k in a if k not in ignored and not k.endswith("running_mean")]
    assert any(k.endswith("running_var") for k in keys)
    # Mean absolute difference over all compared weights: Adam still turns the rounding noise of
    # a few near-zero gradients into small steps, so single elements may differ by ~1e-4.
    def diff(x, y):
        d = torch.cat([(x[k].double() - y[k].double()).abs().ravel() for k in keys])
        return float(d.mean())
    assert a.keys() == b.keys()
    assert diff(a, b) < 2e-6, diff(a, b)
    assert diff(a, c) > 1e-4, diff(a, c)      # the two extra steps did change the weights


def test_training_mixes_a_synthetic_folder_and_a_folder_of_real_clips_on_a_floor(data, tmp_path):
    # A real clip's sequence file: joints on a floor patch, no contact labels, a motion type as behaviour
    # (what `python -m model.data.cmu convert` writes).
    synthetic = load_split(data, "train")
    clip = synthetic[0]
    floor = floor_points(clip.joints)
    real = tmp_path / "real"
    (real / "train").mkdir(parents=True)
    save_sequence(real / "train" / "07_01.npz", MotionSequence(
        joints=clip.joints, scene_points=floor, skeleton="smplx22", fps=30.0, scene_id="07_01", name="07_01",
        behaviour=np.zeros(clip.frames, np.int8), behaviour_names=("walk",)))
    _train(data, tmp_path / "run", "--data", str(real), "--stage", "motion", "--epochs", "1", "--batch-size", "4",
           "--max-steps", "2", "--threads", "1")
    _, meta = read_checkpoint(tmp_path / "run" / "motion.safetensors")
    assert meta.extra["data"] == f"{data.name}+real" and meta.extra["steps"] == 2
    key = torch.load(tmp_path / "run" / "motion_windows.pt", weights_only=False)["key"]
    assert key["sequences"] == [s.name for s in synthetic] + ["07_01"]
    per_clip = {i: n for i, n in zip(*np.unique(np.array(key["items"])[:, 0], return_counts=True))}
    assert per_clip[len(synthetic)] == per_clip[0]      # the real clip gives as many windows as its twin


def test_shares_and_speed_copies_shape_what_training_reads(data, tmp_path):
    _train(data, tmp_path / "run", "--data", str(data), "--share", "0.7,0.3", "--speed-copies", "0.8,1.2",
           "--stage", "motion", "--epochs", "1", "--batch-size", "4", "--max-steps", "2", "--threads", "1")
    _, meta = read_checkpoint(tmp_path / "run" / "motion.safetensors")
    assert meta.extra["recipe"]["share"] == [0.7, 0.3] and meta.extra["recipe"]["no_augment"] is False
    names = torch.load(tmp_path / "run" / "motion_windows.pt", weights_only=False)["key"]["sequences"]
    speeds = {s.name: np.median(np.linalg.norm(np.diff(s.joints[:, 0, :2], axis=0), axis=-1)) * 30
              for s in load_split(data, "train")}
    walking = [name for name, v in speeds.items() if v > 0.5]
    assert walking and {f"{n}_x0.8" for n in walking} | {f"{n}_x1.2" for n in walking} <= set(names)
    r = subprocess.run([sys.executable, "-m", "model.train", "--data", str(data), "--out", str(tmp_path / "bad"),
                        "--share", "1,1", "--stage", "motion"], cwd=REPO, capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert r.returncode != 0 and "2 shares for 1 --data folders" in r.stderr


def test_stage_two_with_contacts_can_start_as_the_ablation(data, tmp_path):
    _train(data, tmp_path, "--stage", "motion", "--no-contact", "--epochs", "1", "--batch-size", "4",
           "--max-steps", "2")
    _train(data, tmp_path / "from", "--stage", "motion", "--epochs", "1", "--batch-size", "4", "--max-steps", "1",
           "--init", str(tmp_path / "motion_nocontact.safetensors"), "--lr", "1e-7")
    ablation, _ = read_checkpoint(tmp_path / "motion_nocontact.safetensors")
    tuned, meta = read_checkpoint(tmp_path / "from" / "motion.safetensors")
    assert meta.config["use_contact"] is True
    # the run's command as typed in the repository, no path of this machine
    assert meta.extra["command"].startswith("python -m model.train --data ") and str(REPO) not in meta.extra["command"]
    old = ablation["g_w1.0.weight"].shape[1]
    assert torch.allclose(tuned["g_w1.0.weight"][:, :old], ablation["g_w1.0.weight"], atol=1e-5)
    assert float(tuned["g_w1.0.weight"][:, old:].abs().max()) < 1e-5      # the contact code's columns
    assert torch.allclose(tuned["x_gru.weight_hh_l0"], ablation["x_gru.weight_hh_l0"], atol=1e-5)
