"""The pose gain of a motion checkpoint, chosen on validation windows (never on a test split).

A network trained on some people forecasts another person's pose with more confidence than it has
earned: moving each forecast pose only part of the way from the last observed pose to the network's
(`forecaster.finish_forecast`) lowers the pose error on people it has not seen. This scores every gain
of a grid on the validation windows (one forecast per window, each gain applied to it after), keeps
the one with the lowest mean pose error and writes it, with the table, into the checkpoint's metadata.

    python -m model.calibrate --motion runs/lite/motion.safetensors \\
        --contact runs/lite/peak/contact.safetensors --data data/cmu:val:10

`--still-speeds` prints instead the mean path error of each speed below which the path of a body seen
standing is damped (`forecaster.with_still_path`), `--pose-speeds` the mean pose error of each speed
below which the pose gain is speed / that speed (`forecaster.finish_forecast`); the forecaster's
STILL_SPEED and POSE_SPEED were chosen so, on the CMU validation split and a synthetic world of other
scenes (`--world`, whose every split is read). They write nothing:

    python -m model.data.synthetic --out data/synthetic_val --sequences 40 --seed 1
    python -m model.calibrate --still-speeds --pose-speeds --data data/cmu:val:10 --world data/synthetic_val:30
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
POSE_SPEEDS = (0.0, 0.4, 0.6, 0.8, 1.0, 1.2)            # m/s; 0: the checkpoint's one pose gain


def _scored(model: Forecaster, windows, settings, score, batch_size: int = 16) -> dict[float, float]:
    """Mean of score(joints [B, P+T, J, 3], raw forecast joints [B, T, J, 3], setting) -> [B, T] (mm) over
    the windows (a `WindowDataset`, train=False) for each setting: one forecast per window."""
    total, count = np.zeros(len(settings)), 0
    for s in range(0, len(windows), batch_size):
        items = [windows[k] for k in range(s, min(s + batch_size, len(windows)))]
        joints = torch.stack([it["joints"] for it in items]).numpy()
        points = torch.stack([it["points"] for it in items]).numpy()
        raw = model.forecast_batch(joints[:, :model.meta.past], points).joints
        for k, setting in enumerate(settings):
            total[k] += score(joints, raw, setting).mean(1).sum()
        count += len(items)
    return {float(v): float(t / max(count, 1)) for v, t in zip(settings, total)}


def _check_raw(model: Forecaster) -> None:
    if model.pose_gain != 1.0 or model.pose_speed or model.keep_lengths or model.still_speed:
        raise ValueError("score on a forecaster without its own gain, speeds and length fixing "
                         "(pose_gain=1.0, pose_speed=0, still_speed=0, keep_lengths=False)")


def pose_gain_errors(model: Forecaster, windows, gains=GAINS, batch_size: int = 16) -> dict[float, float]:
    """Mean pose error (mm) over the windows (a `WindowDataset`, train=False) for each gain."""
    _check_raw(model)
    sk, p = model.skeleton, model.meta.past
    return _scored(model, windows, gains, lambda j, raw, g: pose_error(finish_forecast(raw, j[:, :p], sk, g),
                                                                       j[:, p:], sk.root), batch_size)


def pose_speed_errors(model: Forecaster, windows, speeds=POSE_SPEEDS, batch_size: int = 16) -> dict[float, float]:
    """Mean pose error (mm) for each pose speed (`finish_forecast`; 0: the checkpoint's one pose gain)."""
    _check_raw(model)
    sk, p, fps = model.skeleton, model.meta.past, model.meta.fps
    gain = float(model.meta.extra.get("pose_gain", 1.0))

    def score(j, raw, v):
        return pose_error(finish_forecast(raw, j[:, :p], sk, gain, fps=fps, pose_speed=v), j[:, p:], sk.root)
    return _scored(model, windows, speeds, score, batch_size)


def still_speed_errors(model: Forecaster, windows, speeds=STILL_SPEEDS, batch_size: int = 16) -> dict[float, float]:
    """Mean path error (mm) over the windows for each still speed (`with_still_path`; 0: the network's path)."""
    _check_raw(model)
    root, p, fps = model.skeleton.root, model.meta.past, model.meta.fps

    def score(j, raw, v):
        return path_error(with_still_path(raw, j[:, :p], root, fps, v) if v > 0 else raw, j[:, p:], root)
    return _scored(model, windows, speeds, score, batch_size)


def print_sweep(what: str, errors, model: Forecaster, sets: list, values) -> float:
    """The table of errors(model, windows) (one of the `*_errors` above) for each (name, windows) of
    `sets`, and the value that lowers the error most over all of them together (the sum of each set's
    relative change from the first value); returns it."""
    tables = {name: errors(model, ds) for name, ds in sets}
    change = {v: sum(t[v] / t[values[0]] - 1 for t in tables.values()) for v in values}
    best = min(change, key=change.get)
    print(f"{what} | " + " | ".join(f"{name} (mm)" for name in tables))
    for v in values:
        print(f"{'off' if v == 0 else v:>{len(what)}} | " + " | ".join(f"{t[v]:.1f}" for t in tables.values())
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
    ap.add_argument("--pose-speeds", action="store_true",
                    help="print the pose error of each pose speed instead (forecaster.POSE_SPEED); write nothing")
    ap.add_argument("--threads", type=int, default=0)
    a = ap.parse_args(argv)
    if not a.data and not a.world:
        ap.error("give validation windows: --data DIR:val[:STRIDE]")
    sweep = a.still_speeds or a.pose_speeds
    if not sweep and (a.world or not a.motion):
        ap.error("--motion is required and --world is for --still-speeds and --pose-speeds only")
    if a.threads:
        torch.set_num_threads(a.threads)
    model = Forecaster.from_files(a.contact if a.motion else None, a.motion, device="cpu", keep_lengths=False,
                                  pose_gain=1.0, pose_speed=0.0, stand=False, still_speed=0.0)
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
        best = print_sweep("still speed (m/s): path mean", still_speed_errors, model, windows, STILL_SPEEDS)
        print(f"best: still speed {best:g} m/s (forecaster.STILL_SPEED)")
    if a.pose_speeds:
        best = print_sweep("pose speed (m/s): pose mean", pose_speed_errors, model, windows, POSE_SPEEDS)
        print(f"best: pose speed {best:g} m/s (forecaster.POSE_SPEED)")
    if sweep:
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
