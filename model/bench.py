"""Benchmark the two-stage forecast on this machine, numpy engine and PyTorch side by side (`make bench-model`).

P=30, T=60, J=22, batch 1, the shipped `lite` weights (weights/), the shipped N = 2048 points first and
other sizes after. Each backend runs in a process of its own, so its peak memory and its start are its
own: printed per backend and size are the median latency of a forecast, its steps, the first forecast
of the process, the time to import and load, and the peak resident memory of the process. The scene is
the demo room's surfaces (`--scene demo`, what a user forecasts on) or points uniform in a box (`random`).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

BACKENDS = ("numpy", "torch")


def scene_inputs(kind: str, num_points: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(past joints [30, 22, 3], scene points [N, 3]) in world space."""
    g = np.random.default_rng(seed)
    if kind == "demo":
        from .world.demo_world import demo_world
        from .world.surfaces import sample_box_surfaces
        world = demo_world(0)
        f = world.forecast_frame
        points = sample_box_surfaces(world.scene, g)
        near = points[np.linalg.norm(points - world.joints[f, 0], axis=1) < 2.5]
        return world.joints[f - 29:f + 1], near[g.choice(len(near), num_points, replace=False)]
    rest = g.normal(size=(22, 3)).astype(np.float32) * 0.3 + np.array([0, 0, 1.0], np.float32)
    past = rest[None] + np.arange(30, dtype=np.float32)[:, None, None] * np.array([0.04, 0.0, 0.0], np.float32)
    return past, g.uniform(-2.0, 2.0, size=(num_points, 3)).astype(np.float32) + past[-1, 0]


def run_one(backend: str, config: str, inputs: str, repeats: int, threads: int) -> dict:
    """One process's measurements (called in a fresh process by `main`) on the inputs in an .npz file
    (`past`, `points`, `scene`), written by `main` so that making them costs this process nothing."""
    with np.load(inputs) as data:
        past, pts, scene = data["past"], data["points"], str(data["scene"])
    num_points = len(pts)
    t0 = time.perf_counter()
    from .forecaster import Forecaster
    if config == "paper":
        forecaster = _paper_forecaster(num_points, threads)
    else:
        forecaster = Forecaster.from_files(backend=backend, device="cpu", threads=threads)
    loaded = time.perf_counter() - t0
    t1 = time.perf_counter()
    forecaster.forecast(past, pts)
    first = time.perf_counter() - t1
    totals, steps = [], {}
    for _ in range(repeats):
        t2 = time.perf_counter()
        out = forecaster.forecast(past, pts)
        totals.append(time.perf_counter() - t2)
        for k, v in out.timings.items():
            steps.setdefault(k, []).append(v)
    version = None
    if backend == "torch":
        import torch
        version = torch.__version__
    return {"backend": backend, "config": config, "num_points": num_points, "threads": threads, "repeats": repeats,
            "scene": scene, "median_ms": 1000 * statistics.median(totals),
            "steps_ms": {k: 1000 * statistics.median(v) for k, v in steps.items()},
            "first_ms": 1000 * first, "load_ms": 1000 * loaded, "torch": version,
            "peak_rss_mb": peak_rss_mb()}


def peak_rss_mb() -> float:
    """This process's peak resident memory (MB). Linux: VmHWM, whose count starts at exec; ru_maxrss
    there keeps the parent's peak at fork, so a child started by a big parent would report the parent's."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    per_mb = 2 ** 20 if sys.platform == "darwin" else 2 ** 10          # bytes on macOS, kB elsewhere
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / per_mb


def _paper_forecaster(num_points: int, threads: int):
    """The authors' contact network (random weights: its latency does not depend on them) on PyTorch."""
    import torch

    from .checkpoint import CheckpointMeta
    from .contact_net import ContactNet, ContactNetConfig
    from .forecaster import Forecaster
    from .motion_net import MotionNet, MotionNetConfig
    torch.manual_seed(0)
    motion = MotionNet(MotionNetConfig.lite())
    meta = CheckpointMeta(stage="motion", config=motion.config.to_dict(), skeleton="smplx22", num_points=num_points)
    contact = ContactNet(ContactNetConfig.paper())
    return Forecaster(contact, motion, meta, device="cpu", backend="torch", threads=threads)


def _row(label: str, values: list) -> str:
    return f"{label:<22}" + "".join(f"{v:>14}" for v in values)


def print_table(results: list[dict]) -> None:
    """One block per point count: a column per backend."""
    for n in dict.fromkeys(r["num_points"] for r in results):
        rows = [r for r in results if r["num_points"] == n]
        r0 = rows[0]
        print(f"\n== N = {n}: {r0['threads']} threads, {r0['repeats']} forecasts after one, scene: {r0['scene']} ==")
        print(_row("", [f"{r['backend']}" + (" (paper)" if r["config"] == "paper" else "") for r in rows]))
        print(_row("median forecast", [f"{r['median_ms']:.1f} ms" for r in rows]))
        for step in r0["steps_ms"]:
            print(_row(f"  {step}", [f"{r['steps_ms'].get(step, 0.0):.1f} ms" for r in rows]))
        print(_row("first forecast", [f"{r['first_ms']:.0f} ms" for r in rows]))
        print(_row("import + load", [f"{r['load_ms']:.0f} ms" for r in rows]))
        print(_row("peak RSS (process)", [f"{r['peak_rss_mb']:.0f} MB" for r in rows]))
    versions = {r["torch"] for r in results if r["torch"]}
    print(f"\nnumpy {np.__version__}" + (f", torch {', '.join(sorted(versions))}" if versions else ""))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backends", nargs="+", default=list(BACKENDS), choices=BACKENDS)
    ap.add_argument("--points", type=int, nargs="+", default=[2048, 5000],
                    help="scene point counts, the shipped 2048 first (default: 2048 5000)")
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--scene", choices=("demo", "random"), default="demo")
    ap.add_argument("--paper", action="store_true", help="also the authors' contact network on PyTorch (slow)")
    ap.add_argument("--one", nargs=3, metavar=("BACKEND", "CONFIG", "INPUTS"), help=argparse.SUPPRESS)
    ap.add_argument("--json", help="also write the results to this JSON file")
    a = ap.parse_args(argv)
    if a.one:
        print(json.dumps(run_one(a.one[0], a.one[1], a.one[2], a.repeats, a.threads)))
        return
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in a.points:
            inputs = os.path.join(tmp, f"inputs_{n}.npz")
            past, pts = scene_inputs(a.scene, n)
            np.savez(inputs, past=past, points=pts, scene=a.scene)
            for backend, config in [(b, "lite") for b in a.backends] + ([("torch", "paper")] if a.paper else []):
                reps = a.repeats if config == "lite" else max(3, a.repeats // 6)
                cmd = [sys.executable, "-m", "model.bench", "--one", backend, config, inputs, "--repeats", str(reps),
                       "--threads", str(a.threads)]
                out = subprocess.run(cmd, capture_output=True, text=True)
                if out.returncode != 0:
                    sys.exit(f"benchmark of {backend} ({config}, N = {n}) failed:\n{out.stderr}")
                results.append(json.loads(out.stdout.strip().splitlines()[-1]))
                print(f"{backend:>6} {config} N = {n}: median {results[-1]['median_ms']:.1f} ms", flush=True)
    print_table(results)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(results, fh, indent=2)


if __name__ == "__main__":
    main()
