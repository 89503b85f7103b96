"""The pose gain of a motion checkpoint, chosen on validation windows (never on a test split).

A network trained on some people forecasts another person's pose with more confidence than it has
earned: moving each forecast pose only part of the way from the last observed pose to the network's
(`forecaster.finish_forecast`) lowers the pose error on people it has not seen. This scores every gain
of a grid on the validation windows (one forecast per window, each gain applied to it after), keeps
the one with the lowest mean pose error and writes it, with the table, into the checkpoint's metadata.

    python -m model.calibrate --motion runs/lite/motion.safetensors \\
        --contact runs/lite/peak/contact.safetensors --data data/cmu:val:10
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from .checkpoint import read_checkpoint, save_checkpoint
from .forecaster import Forecaster, finish_forecast
from .metrics import pose_error

GAINS = tuple(np.round(np.arange(0.2, 1.01, 0.1), 2))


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
    ap.add_argument("--motion", required=True, help="the motion checkpoint to calibrate (rewritten in place)")
    ap.add_argument("--contact", help="the stage-1 checkpoint it forecasts with (none for the ablation)")
    ap.add_argument("--data", required=True, action="append", metavar="DIR:SPLIT[:STRIDE]",
                    help="validation windows, e.g. data/cmu:val:10 (a test split is refused)")
    ap.add_argument("--threads", type=int, default=0)
    a = ap.parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    model = Forecaster.from_files(a.contact, a.motion, device="cpu", keep_lengths=False, pose_gain=1.0)
    if model.motion_net.config.use_contact and not a.contact:
        ap.error(f"{a.motion} forecasts with contacts: give its stage-1 checkpoint as --contact")
    sequences = []
    for spec in a.data:
        folder, _, rest = spec.partition(":")
        split, _, stride = rest.partition(":")
        if split != "val":
            ap.error(f"--data {spec}: the gain is chosen on validation splits only (DIR:val)")
        sequences.append((load_split(folder, "val"), int(stride or 10)))
    table = {}
    for seqs, stride in sequences:
        ds = WindowDataset(seqs, num_points=model.meta.num_points, radius=model.meta.radius, stride=stride)
        for g, e in pose_gain_errors(model, ds).items():
            table[g] = table.get(g, 0.0) + e / len(sequences)
    best = min(table, key=lambda g: (round(table[g], 1), -g))
    for g, e in table.items():
        print(f"pose gain {g:.1f}: mean pose error {e:.1f} mm" + ("   <- kept" if g == best else ""))
    write_pose_gain(Path(a.motion), best, table, " + ".join(a.data))
    print(f"wrote pose_gain {best:g} into {a.motion}")


if __name__ == "__main__":
    main()
