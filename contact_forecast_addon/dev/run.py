"""Run the demo or the benchmark headless, with the extension installed into the bpy module.

From the repository root::

    python -m contact_forecast_addon.dev.run demo  --extension dist/contact_forecast-<version>.zip --out demo_out
    python -m contact_forecast_addon.dev.run bench --extension dist/contact_forecast-<version>.zip --out bench_out

(`make demo` and `make bench` build the zip and run these.) Blender's user folders point into
`--out`, so the install never touches the user's own Blender. The scenes are built from this source
tree (demo_scene.py, whole_path_bench.py); the forecast runs in the installed extension, reached
through its API the way the batch command reaches it (cli/blender_setup.py).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from ..cli.blender_setup import EXTENSION_ROOT, isolate_user_resources, load_api
from . import demo_scene, large_scene_bench, whole_path_bench


def demo_command(opts) -> int:
    """Build, forecast, render and check the demo; exit 1 when a check fails."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    api = load_api(bpy, opts.extension)
    t0 = time.perf_counter()
    report = demo_scene.run_demo(bpy, api, opts.out, seed=opts.seed)
    report["timings_s"]["demo_total"] = time.perf_counter() - t0
    print(json.dumps(report, indent=1))
    for problem in report["checks"]["problems"]:
        print(f"demo check failed: {problem}", file=sys.stderr)
    return 0 if report["checks"]["ok"] else 1


def bench_command(opts) -> int:
    """Time the whole path on the benchmark scene; writes bench.json into --out."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    api = load_api(bpy, opts.extension)
    built = whole_path_bench.build_bench_scene(bpy, api, seed=opts.seed)
    blend = os.path.join(os.path.abspath(opts.out), "bench.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    cold = _cold_forecast(opts, blend, built["rig"].name, built["frame"])
    warm = whole_path_bench.time_forecasts(bpy, api, built["rig"], built["frame"], runs=opts.runs)
    extend = whole_path_bench.time_extend(bpy, api, built["rig"], built["frame"])
    live = whole_path_bench.time_live_updates(bpy, api, built["rig"], built["frame"], runs=opts.runs)
    keying = whole_path_bench.time_keying(bpy, api, built["rig"])
    large = {kind: _large_scene(opts, kind) for kind in large_scene_bench.SCENES}
    report = {"triangles": built["triangles"], "warm_median_s": warm, "cold_s": cold, "extend": extend,
              "live": live, "keying": keying, "large_scenes": large, "blender": bpy.app.version_string,
              "threads": opts.threads}
    with open(os.path.join(opts.out, "bench.json"), "w") as fh:
        json.dump(report, fh, indent=1)
    print(f"scene: {built['triangles']:,} evaluated triangles; Blender {bpy.app.version_string}; "
          f"torch threads {opts.threads}")
    print("warm forecast, median of", opts.runs, "runs:")
    for step, seconds in warm.items():
        print(f"  {step:<16} {seconds * 1000:8.1f} ms")
    print(f"cold forecast (fresh process: bpy, file, add-on, weights, forecast): {cold['total_s'] * 1000:.0f} ms "
          f"(forecast call {cold['forecast_s'] * 1000:.0f} ms)")
    print(f"extend to {extend['seconds']:g} s: {extend['extend_s'] * 1000:.0f} ms against "
          f"{extend['forecast_s'] * 1000:.0f} ms for one forecast ({extend['ratio']:.2f}x; blocks "
          + " / ".join(f"{s * 1000:.0f}" for s in extend["blocks_s"]) + " ms)")
    print(f"live update (one key changed, scene unchanged): {live['live_update_s'] * 1000:.0f} ms to the keys "
          f"written, {live['live_update_shown_s'] * 1000:.0f} ms with the empties, preview and paths shown; "
          f"median of {live['runs']} (scene sample reused in {live['scene_reused']})")
    print(f"keying {keying['keys']} keys: bulk {keying['bulk_s'] * 1000:.1f} ms, per-key keyframe_insert "
          f"{keying['per_key_keyframe_insert_s'] * 1000:.1f} ms ({keying['speedup']:.0f}x)")
    here = report['warm_median_s']['sample_scene'] * 1000
    print(f"scene sampling, each large scene in its own process ({here:.0f} ms in the scene above):")
    print(f"  {'scene':<11} {'triangles':>11} {'first':>8} {'warm':>8} {'edited':>8} {'reused':>8} "
          f"{'forecast':>9} {'memory':>9}")
    for kind, r in large.items():
        print(f"  {kind:<11} {r['triangles']:>11,} {r['first_sample_s'] * 1000:>6.0f}ms "
              f"{r['warm_sample_s'] * 1000:>6.0f}ms {r['after_edit_sample_s'] * 1000:>6.0f}ms "
              f"{r['reused_sample_s'] * 1000:>6.0f}ms "
              f"{r['warm_forecast_s'] * 1000:>7.0f}ms "
              f"{r['memory_increase_mb']:>6.0f} MB")
    return 0


def large_command(opts) -> int:
    """One large scene (--scene), timed in this process; its report is the last line printed."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    api = load_api(bpy, opts.extension)
    built = large_scene_bench.build_large_scene(bpy, api, opts.scene, seed=opts.seed)
    print(json.dumps(large_scene_bench.time_large_scene(bpy, api, built)))
    return 0


def _large_scene(opts, kind: str) -> dict:
    cmd = [sys.executable, "-m", "contact_forecast_addon.dev.run", "large", "--scene", kind, "--seed", str(opts.seed),
           "--threads", str(opts.threads), "--out", os.path.join(opts.out, f"large_{kind}")]
    if opts.extension:
        cmd += ["--extension", opts.extension]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
    if proc.returncode != 0:
        raise RuntimeError(f"the large scene {kind!r} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}")
    return json.loads([line for line in proc.stdout.splitlines() if line.startswith("{")][-1])


def _cold_forecast(opts, blend: str, rig: str, frame: int) -> dict:
    """One forecast in a fresh process on the saved file: the whole process (bpy import, file open,
    add-on enable, then the engine import, weight loading and the forecast) and the forecast call alone."""
    code = (
        "import sys, time, json; sys.path.insert(0, sys.argv[1]); import bpy;"
        "from contact_forecast_addon.cli.blender_setup import load_api;"
        "bpy.ops.wm.open_mainfile(filepath=sys.argv[2]); api = load_api(bpy, None);"
        "torch_before = 'torch' in sys.modules; t0 = time.perf_counter();"
        "api.forecast(bpy.context, bpy.data.objects[sys.argv[3]], frame=int(sys.argv[4]));"
        "print(json.dumps({'forecast_s': time.perf_counter() - t0, 'torch_imported_before': torch_before}))")
    t0 = time.perf_counter()
    env = dict(os.environ, OMP_NUM_THREADS=str(opts.threads))
    proc = subprocess.run([sys.executable, "-c", code, EXTENSION_ROOT, blend, rig, str(frame)],
                          capture_output=True, text=True, env=env, timeout=600)
    total = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"the cold forecast failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}")
    last = [line for line in proc.stdout.splitlines() if line.startswith("{")][-1]
    return {"total_s": total, **json.loads(last)}


def run_dev_tool(argv=None) -> int:
    """The command line: `demo` or `bench`, with the extension zip to install and the output folder."""
    ap = argparse.ArgumentParser(prog="python -m contact_forecast_addon.dev.run", description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=["demo", "bench", "large"])
    ap.add_argument("--scene", choices=large_scene_bench.SCENES, default="instances",
                    help="large: which large scene to time (bench runs each)")
    ap.add_argument("--extension", help="the built extension zip to install (default: the installed one)")
    ap.add_argument("--out", required=True, help="folder for the .blend, renders and reports")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--runs", type=int, default=7, help="bench: warm forecasts timed")
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    opts = ap.parse_args(argv)
    os.makedirs(opts.out, exist_ok=True)
    os.environ["OMP_NUM_THREADS"] = str(opts.threads)
    isolate_user_resources(os.path.join(opts.out, "blender_user"))
    return {"demo": demo_command, "bench": bench_command, "large": large_command}[opts.what](opts)


if __name__ == "__main__":
    sys.exit(run_dev_tool())
