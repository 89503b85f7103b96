"""Benchmark one full two-stage forecast on this machine (`make bench-model`).

P=30, T=60, J=22, N=5000, batch 1, randomly initialised networks (latency does not depend on the
weights). Prints, for `lite` and `paper`: median latency, the time of each block, parameter counts
and peak memory. Each config runs in its own process so that its peak memory is its own.
"""
from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from collections import defaultdict

import numpy as np
import torch


def _block_timer(net: torch.nn.Module, prefix: str, times: dict):
    """Forward hooks that add each direct child's wall time (ModuleLists: each entry) to `times`."""
    def children(module, name):
        for child_name, child in module.named_children():
            full = f"{name}.{child_name}"
            if isinstance(child, torch.nn.ModuleList):
                yield from ((f"{full}[{i}]", c) for i, c in enumerate(child))
            else:
                yield full, child
    for name, child in children(net, prefix):
        start = {}
        child.register_forward_pre_hook(lambda m, a, s=start: s.__setitem__("t", time.perf_counter()))
        child.register_forward_hook(
            lambda m, a, o, s=start, n=name: times[n].append(time.perf_counter() - s["t"]))


def _inputs(num_points: int, seed: int = 0):
    from .skeleton import SMPLX22
    g = np.random.default_rng(seed)
    rest = g.normal(size=(22, 3)).astype(np.float32) * 0.3 + np.array([0, 0, 1.0], np.float32)
    t = np.arange(30, dtype=np.float32)[:, None, None]
    past = rest[None] + t * np.array([0.04, 0.0, 0.0], np.float32)
    pts = g.uniform(-2.0, 2.0, size=(num_points, 3)).astype(np.float32) + past[-1, SMPLX22.root]
    return past, pts


def run_one(config: str, num_points: int, repeats: int, threads: int) -> dict:
    from .checkpoint import CheckpointMeta
    from .contact_net import ContactNet, ContactNetConfig
    from .forecaster import Forecaster
    from .motion_net import MotionNet, MotionNetConfig

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    ccfg = getattr(ContactNetConfig, config)(num_joints=22)
    mcfg = getattr(MotionNetConfig, config)(num_joints=22, root=0)
    cnet, mnet = ContactNet(ccfg), MotionNet(mcfg)
    meta = CheckpointMeta(stage="motion", config=mcfg.to_dict(), skeleton="smplx22",
                          num_points=num_points)
    f = Forecaster(cnet, mnet, meta, device="cpu")
    times: dict = defaultdict(list)
    _block_timer(cnet, "contact_net", times)
    past, pts = _inputs(num_points)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    f.forecast(past, pts)                                   # warm-up
    for k in list(times):
        times[k].clear()
    totals, steps = [], defaultdict(list)
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = f.forecast(past, pts)
        totals.append(time.perf_counter() - t0)
        for k, v in out.timings.items():
            steps[k].append(v)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss

    def count(m):
        return sum(p.numel() for p in m.parameters())
    return {
        "config": config, "num_points": num_points, "threads": threads, "repeats": repeats,
        "median_ms": 1000 * statistics.median(totals),
        "steps_ms": {k: 1000 * statistics.median(v) for k, v in steps.items()},
        "blocks_ms": {k: 1000 * statistics.median(v) for k, v in times.items() if v},
        "params": {"contact_net": count(cnet), "motion_net": count(mnet)},
        "peak_rss_mb": peak / 1024, "peak_rss_increase_mb": (peak - before) / 1024,
    }


def _print(r: dict) -> None:
    print(f"\n== {r['config']}: N={r['num_points']}, {r['threads']} threads, {r['repeats']} runs ==")
    print(f"median latency        {r['median_ms']:9.1f} ms")
    for k, v in r["steps_ms"].items():
        print(f"  step {k:<16} {v:9.1f} ms")
    for k, v in r["blocks_ms"].items():
        print(f"    block {k:<28} {v:8.2f} ms")
    p = r["params"]
    print(f"parameters            contact {p['contact_net']:,}   motion {p['motion_net']:,}")
    print(f"peak memory (RSS)     {r['peak_rss_mb']:9.0f} MB  "
          f"(+{r['peak_rss_increase_mb']:.0f} MB during the forecasts)")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", nargs="+", default=["lite", "paper"])
    ap.add_argument("--points", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=0, help="0: 30 for lite, 5 for paper")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--json", help="also write the results to this JSON file")
    a = ap.parse_args(argv)
    if a.one:
        print(json.dumps(run_one(a.configs[0], a.points, a.repeats, a.threads)))
        return
    results = []
    for cfg in a.configs:
        reps = a.repeats or (30 if cfg == "lite" else 5)
        out = subprocess.run([sys.executable, "-m", "model.bench", "--one", "--configs", cfg,
                              "--points", str(a.points), "--repeats", str(reps),
                              "--threads", str(a.threads)], capture_output=True, text=True)
        if out.returncode != 0:
            sys.exit(f"benchmark of {cfg} failed:\n{out.stderr}")
        r = json.loads(out.stdout.strip().splitlines()[-1])
        results.append(r)
        _print(r)
    print(f"\ntorch {torch.__version__}, CUDA: "
          f"{'available' if torch.cuda.is_available() else 'not available (untested here)'}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(results, fh, indent=2)


if __name__ == "__main__":
    main()
