"""How the error of an extended forecast (model/extend.py) grows with its blocks, against holding the
last pose and keeping the last velocity over the same seconds: `python -m model.extend_eval` (also
`make evaluate`) writes results/extend.{json,md} and results/extend_error.png."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from .extend import blocks_for, extend_forecast
from .metrics import path_error, pose_error


def points_around(cloud: np.ndarray, roots: np.ndarray, radius: float, count: int, rng) -> np.ndarray:
    """[B, count, 3] points of `cloud` [M, 3] within `radius` of each root (repeats when too few; the
    nearest points when none are that close)."""
    out = np.empty((len(roots), count, 3))
    for b, r in enumerate(roots):
        d = np.linalg.norm(cloud - r, axis=1)
        near = np.flatnonzero(d <= radius)
        if len(near) == 0:
            near = np.argsort(d)[:count]
        out[b] = cloud[rng.choice(near, count, replace=len(near) < count)]
    return out


def windows_of(sequences, past: int, frames: int, stride: int) -> list[tuple[int, int]]:
    return [(i, s) for i, seq in enumerate(sequences) for s in range(0, seq.frames - past - frames + 1, stride)]


def growth(forecaster, sequences, frames: int, stride: int, seed: int = 0, batch: int = 8) -> dict:
    """Path and pose error (mm) of the extended forecast and of holding the last pose and keeping the
    last velocity, per frame (means over windows) and per block, over every window of `sequences`
    with `frames` future frames."""
    meta, root = forecaster.meta, forecaster.skeleton.root
    rng = np.random.default_rng(seed)
    wins = windows_of(sequences, meta.past, frames, stride)
    sums = {m: {"path": np.zeros(frames), "pose": np.zeros(frames)} for m in ("model", "zero_velocity",
                                                                              "constant_velocity")}
    for at in range(0, len(wins), batch):
        chunk = wins[at:at + batch]
        joints = np.stack([sequences[i].joints[s:s + meta.past + frames] for i, s in chunk]).astype(np.float64)
        past, true = joints[:, :meta.past], joints[:, meta.past:]

        def near(roots, chunk=chunk):
            return np.stack([points_around(sequences[i].scene_points, r[None], meta.radius, meta.num_points,
                                           rng)[0] for (i, _), r in zip(chunk, roots)])

        model = extend_forecast(forecaster, past, near, frames).joints
        step = np.arange(1, frames + 1)[None, :, None, None]
        held = np.repeat(past[:, -1:], frames, axis=1)
        moving = past[:, -1:] + step * (past[:, -1:] - past[:, -2:-1])
        for name, pred in (("model", model), ("zero_velocity", held), ("constant_velocity", moving)):
            sums[name]["path"] += path_error(pred, true, root).sum(0)
            sums[name]["pose"] += pose_error(pred, true, root).sum(0)
    n = max(1, len(wins))
    per_frame = {m: {k: (v / n).tolist() for k, v in d.items()} for m, d in sums.items()}
    t = meta.future
    per_block = {m: {k: [float(np.mean(v[b * t:(b + 1) * t])) for b in range(blocks_for(frames, t))]
                     for k, v in d.items()} for m, d in per_frame.items()}
    return {"windows": len(wins), "clips": len({i for i, _ in wins}), "frames": frames, "fps": meta.fps,
            "per_frame": per_frame, "per_block": per_block}


def markdown(results: dict) -> str:
    lines = ["# Longer forecasts: the error per block of 2 s", "",
             "Mean over the frames of each block (mm); `python -m model.extend_eval`.", ""]
    for name, r in results.items():
        blocks = len(r["per_block"]["model"]["path"])
        lines += [f"## {name}: {r['windows']} windows of {r['clips']} clips, {r['frames'] / r['fps']:g} s", "",
                  "| method | " + " | ".join(f"path {2 * b}-{2 * b + 2} s" for b in range(blocks)) + " | "
                  + " | ".join(f"pose {2 * b}-{2 * b + 2} s" for b in range(blocks)) + " |",
                  "|---|" + "---:|" * (2 * blocks)]
        for method, d in r["per_block"].items():
            lines.append(f"| {method} | " + " | ".join(f"{v:.0f}" for v in d["path"] + d["pose"]) + " |")
        lines.append("")
    return "\n".join(lines)


def plot(results: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    styles = {"model": "-", "zero_velocity": ":", "constant_velocity": "--"}
    for (name, r), colour in zip(results.items(), ("tab:blue", "tab:orange", "tab:green")):
        seconds = np.arange(1, r["frames"] + 1) / r["fps"]
        for method, d in r["per_frame"].items():
            for ax, key in zip(axes, ("path", "pose")):
                ax.plot(seconds, d[key], styles[method], color=colour, label=f"{name}: {method}")
    top = max(max(d["pose"]) for r in results.values() for m, d in r["per_frame"].items() if m != "constant_velocity")
    axes[1].set_ylim(0, 1.6 * top)             # keeping the last velocity bends the pose off the scale
    axes[1].set_title("pose (constant velocity leaves the scale)", fontsize=9)
    axes[0].set_title("root path", fontsize=9)
    for ax, key in zip(axes, ("root path error (mm)", "pose error (mm)")):
        ax.set_xlabel("seconds after the last observed frame")
        ax.set_ylabel(key)
        for s in range(2, int(max(r["frames"] for r in results.values()) / 30) + 1, 2):
            ax.axvline(s, color="0.85", lw=0.8)
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def replot(json_path: Path, png_path: Path) -> None:
    """The figure again from a written extend.json."""
    plot(json.loads(Path(json_path).read_text()), png_path)


def main(argv=None) -> None:
    from .checkpoint import WEIGHTS_DIR
    from .data.sequence_io import load_split
    from .forecaster import Forecaster

    ap = argparse.ArgumentParser(description="How the error of an extended forecast grows with its blocks.")
    ap.add_argument("--data", action="append", default=[], metavar="DIR[:SPLIT]",
                    help="a folder of sequence files and its split (default: test); repeat it")
    ap.add_argument("--weights", default=str(WEIGHTS_DIR))
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--stride", type=int, default=60, help="frames between window starts")
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--out", default="results")
    a = ap.parse_args(argv)
    weights = Path(a.weights)
    model = Forecaster.from_files(weights / "contact_lite.safetensors", weights / "motion_lite.safetensors",
                                  backend="numpy", threads=a.threads or None)
    frames = int(round(a.seconds * model.meta.fps))
    results = {}
    for spec in a.data or ["data/synthetic:test"]:
        folder, _, split = spec.partition(":")
        split = split or "test"
        sequences = [s for s in load_split(folder, split) if s.frames >= model.meta.past + frames]
        if not sequences:
            print(f"{folder}:{split}: no clip holds {model.meta.past + frames} frames; left out")
            continue
        results[f"{Path(folder).name}:{split}"] = growth(model, sequences, frames, a.stride)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "extend.json").write_text(json.dumps(results, indent=1))
    (out / "extend.md").write_text(markdown(results))
    plot(results, out / "extend_error.png")
    print(markdown(results))


if __name__ == "__main__":
    main()
