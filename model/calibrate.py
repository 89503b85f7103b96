"""The pose gain of a motion checkpoint, chosen on validation windows (never on a test split).

A network trained on some people forecasts another person's pose with more confidence than it has
earned: moving each forecast pose only part of the way from the last observed pose to the network's
(`forecaster.finish_forecast`) lowers the pose error on people it has not seen. This scores every gain
of a grid on the validation windows (one forecast per window, each gain applied to it after), keeps
the one with the lowest mean pose error and writes it, with the table, into the checkpoint's metadata.

    python -m model.calibrate --motion runs/lite/motion.safetensors \\
        --contact runs/lite/peak/contact.safetensors --data data/cmu:val:10

`--still-speeds` prints instead the mean path error of each speed below which the path of a body seen
standing is damped (`forecaster.with_still_path`; the forecaster's STILL_SPEED was chosen so, on the
CMU validation split and a synthetic world of other scenes, `--world`, whose every split is read), and
writes nothing:

    python -m model.data.synthetic --out data/synthetic_val --sequences 40 --seed 1
    python -m model.calibrate --still-speeds --data data/cmu:val:10 --world data/synthetic_val:30
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from .checkpoint import read_checkpoint, save_checkpoint
from .forecaster import Forecaster, finish_forecast, with_still_path
from .metrics import path_error, pose_error

GAINS = tuple(np.round(np.arange(0.2, 1.01, 0.1), 2))
STILL_SPEEDS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.6, 0.8)       # m/s; 0: not damped


def pose_gain_errors(model: Forecaster, windows, gains=GAINS, batch_size: int = 16) -> dict[float, float]:
    """Mean pose error (mm) over the windows (a `WindowDataset`, train=False) for each gain."""
    if model.pose_gain != 1.0 or model.keep_lengths:
        raise ValueError("score the gains on a forecaster without its own gain and length fixing "
                         "(pose_gain=1.0, keep_lengths=False)")
    sk, p = model.skeleton, model.meta.past
    total, count = np.zeros(len(gains)), 0
    for s in range(0, len(windows), batch_size):
        items = [windows[k] for k in range(s, min(s + batch_size, len(windows)))]
        joints = torch.stack([it["joints"] for it in items]).numpy()
        points = torch.stack([it["points"] for it in items]).numpy()
        raw = model.forecast_batch(joints[:, :p], points).joints
        for g, gain in enumerate(gains):
            out = finish_forecast(raw, joints[:, :p], sk, gain)
            total[g] += pose_error(out, joints[:, p:], sk.root).mean(1).sum()
        count += len(items)
    return {float(g): float(t / max(count, 1)) for g, t in zip(gains, total)}


def still_speed_errors(model: Forecaster, windows, speeds=STILL_SPEEDS, batch_size: int = 16) -> dict[float, float]:
    """Mean path error (mm) over the windows for each still speed (`with_still_path`; 0: the network's path)."""
    if model.still_speed:
        raise ValueError("score the still speeds on a forecaster without its own (still_speed=0)")
    root, p = model.skeleton.root, model.meta.past
    total, count = np.zeros(len(speeds)), 0
    for s in range(0, len(windows), batch_size):
        items = [windows[k] for k in range(s, min(s + batch_size, len(windows)))]
        joints = torch.stack([it["joints"] for it in items]).numpy()
        points = torch.stack([it["points"] for it in items]).numpy()
        raw = model.forecast_batch(joints[:, :p], points).joints
        for k, v in enumerate(speeds):
            out = with_still_path(raw, joints[:, :p], root, model.meta.fps, v) if v > 0 else raw
            total[k] += path_error(out, joints[:, p:], root).mean(1).sum()
        count += len(items)
    return {float(v): float(t / max(count, 1)) for v, t in zip(speeds, total)}


def print_still_speeds(model: Forecaster, sets: list) -> float:
    """The table of `still_speed_errors` for each (name, windows) and the speed that lowers the path
    error most over all of them together (the sum of each set's relative change); returns it."""
    tables = {name: still_speed_errors(model, ds) for name, ds in sets}
    change = {v: sum(t[v] / t[0.0] - 1 for t in tables.values()) for v in STILL_SPEEDS}
    best = min(change, key=change.get)
    print("still speed (m/s) | " + " | ".join(f"{name} path mean (mm)" for name in tables))
    for v in STILL_SPEEDS:
        print(f"{'off' if v == 0 else v:>17} | " + " | ".join(f"{t[v]:.1f}" for t in tables.values())
              + ("   <- best" if v == best else ""))
    return best


def write_pose_gain(path, gain: float, table: dict, data: str) -> None:
    """Store the gain and its table in the checkpoint's metadata (the weights unchanged)."""
    tensors, meta = read_checkpoint(path)
    meta.extra = dict(meta.extra, pose_gain=gain, pose_gain_table={f"{g:g}": e for g, e in table.items()},
                      pose_gain_data=data)
    save_checkpoint(path, tensors, meta)


def main(argv=None) -> None:
    from .data.sequence_io import load_split
    from .data.windows import WindowDataset

    ap = argparse.ArgumentParser(description="Choose a motion checkpoint's pose gain on validation windows.")
    ap.add_argument("--motion", help="the motion checkpoint to calibrate (rewritten in place; the shipped one "
                                     "with --still-speeds)")
    ap.add_argument("--contact", help="the stage-1 checkpoint it forecasts with (none for the ablation)")
    ap.add_argument("--data", action="append", default=[], metavar="DIR:SPLIT[:STRIDE]",
                    help="validation windows, e.g. data/cmu:val:10 (a test split is refused)")
    ap.add_argument("--world", action="append", default=[], metavar="DIR[:STRIDE]",
                    help="with --still-speeds: a world generated for validation apart, every split of it read")
    ap.add_argument("--still-speeds", action="store_true",
                    help="print the path error of each still speed instead (forecaster.STILL_SPEED); write nothing")
    ap.add_argument("--threads", type=int, default=0)
    a = ap.parse_args(argv)
    if not a.data and not a.world:
        ap.error("give validation windows: --data DIR:val[:STRIDE]")
    if not a.still_speeds and (a.world or not a.motion):
        ap.error("--motion is required and --world is for --still-speeds only")
    if a.threads:
        torch.set_num_threads(a.threads)
    model = Forecaster.from_files(a.contact if a.motion else None, a.motion, device="cpu", keep_lengths=False,
                                  pose_gain=1.0, stand=False, still_speed=0.0)
    if model.motion_net.config.use_contact and a.motion and not a.contact:
        ap.error(f"{a.motion} forecasts with contacts: give its stage-1 checkpoint as --contact")
    sequences = []
    for spec in a.data:
        folder, _, rest = spec.partition(":")
        split, _, stride = rest.partition(":")
        if split != "val":
            ap.error(f"--data {spec}: the gain is chosen on validation splits only (DIR:val)")
        sequences.append((spec, load_split(folder, "val"), int(stride or 10)))
    for spec in a.world:
        folder, _, stride = spec.partition(":")
        world = [s for split in ("train", "val", "test") if (Path(folder) / split).is_dir()
                 for s in load_split(folder, split)]
        sequences.append((spec, world, int(stride or 30)))
    windows = [(spec, WindowDataset(seqs, num_points=model.meta.num_points, radius=model.meta.radius, stride=stride))
               for spec, seqs, stride in sequences]
    if a.still_speeds:
        print(f"kept best: still speed {print_still_speeds(model, windows):g} m/s (forecaster.STILL_SPEED)")
        return
    table = {}
    for _, ds in windows:
        for g, e in pose_gain_errors(model, ds).items():
            table[g] = table.get(g, 0.0) + e / len(windows)
    best = min(table, key=lambda g: (round(table[g], 1), -g))
    for g, e in table.items():
        print(f"pose gain {g:.1f}: mean pose error {e:.1f} mm" + ("   <- kept" if g == best else ""))
    write_pose_gain(Path(a.motion), best, table, " + ".join(a.data))
    print(f"wrote pose_gain {best:g} into {a.motion}")

if __name__ == "__main__":
    main()
