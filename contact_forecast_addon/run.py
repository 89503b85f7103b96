"""Run the demo or the benchmark headless, with the extension installed into the bpy module.

    python contact_forecast_addon/run.py demo  --extension dist/contact_forecast-<version>.zip --out demo_out
    python contact_forecast_addon/run.py bench --extension dist/contact_forecast-<version>.zip --out bench_out

(`make demo` and `make bench` build the zip and run these.) Blender's user folders point into
`--out`, so the install never touches the user's own Blender. Plain Python when imported, like
batch.py, whose installer it shares.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import batch  # noqa: E402  (this folder: the shared installer)


def _addon(bpy, extension: str | None, submodule: str):
    """A module of the installed add-on (the API's package is bl_ext.<repository>.contact_forecast.contact_forecast_addon)."""
    api = batch.load_api(bpy, extension)
    return importlib.import_module(f"{api.__name__.rsplit('.', 1)[0]}.{submodule}")


def demo(opts) -> int:
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    mod = _addon(bpy, opts.extension, "demo")
    t0 = time.perf_counter()
    report = mod.run_demo(bpy, opts.out, seed=opts.seed)
    report["timings_s"]["demo_total"] = time.perf_counter() - t0
    print(json.dumps(report, indent=1))
    for problem in report["checks"]["problems"]:
        print(f"demo check failed: {problem}", file=sys.stderr)
    return 0 if report["checks"]["ok"] else 1


def bench(opts) -> int:
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    mod = _addon(bpy, opts.extension, "bench")
    api = batch.load_api(bpy, None)
    built = mod.build_bench_scene(bpy, seed=opts.seed)
    blend = os.path.join(os.path.abspath(opts.out), "bench.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    cold = _cold_forecast(opts, blend, built["rig"].name, built["frame"])
    warm = mod.time_forecasts(bpy, api, built["rig"], built["frame"], runs=opts.runs)
    keying = mod.time_keying(bpy, built["rig"])
    report = {"triangles": built["triangles"], "warm_median_s": warm, "cold_s": cold, "keying": keying,
              "blender": bpy.app.version_string, "threads": opts.threads}
    with open(os.path.join(opts.out, "bench.json"), "w") as fh:
        json.dump(report, fh, indent=1)
    print(f"scene: {built['triangles']:,} evaluated triangles; Blender {bpy.app.version_string}; "
          f"torch threads {opts.threads}")
    print("warm forecast, median of", opts.runs, "runs:")
    for step, seconds in warm.items():
        print(f"  {step:<16} {seconds * 1000:8.1f} ms")
    print(f"cold forecast (fresh process: torch import, weights, forecast): {cold['total_s'] * 1000:.0f} ms "
          f"(forecast call {cold['forecast_s'] * 1000:.0f} ms)")
    print(f"keying {keying['keys']} keys: bulk {keying['bulk_s'] * 1000:.1f} ms, per-key keyframe_insert "
          f"{keying['per_key_keyframe_insert_s'] * 1000:.1f} ms ({keying['speedup']:.0f}x)")
    return 0


def _cold_forecast(opts, blend: str, rig: str, frame: int) -> dict:
    """One forecast in a fresh process on the saved file: the whole process (bpy import, file open,
    add-on enable, then torch import, weight loading and the forecast) and the forecast call alone."""
    code = (
        "import sys, time, json, importlib; sys.path.insert(0, sys.argv[1]); import batch, bpy;"
        "bpy.ops.wm.open_mainfile(filepath=sys.argv[2]); api = batch.load_api(bpy, None);"
        "torch_before = 'torch' in sys.modules; t0 = time.perf_counter();"
        "api.forecast(bpy.context, bpy.data.objects[sys.argv[3]], frame=int(sys.argv[4]));"
        "print(json.dumps({'forecast_s': time.perf_counter() - t0, 'torch_imported_before': torch_before}))")
    t0 = time.perf_counter()
    env = dict(os.environ, OMP_NUM_THREADS=str(opts.threads))
    proc = subprocess.run([sys.executable, "-c", code, os.path.dirname(os.path.abspath(__file__)), blend, rig,
                           str(frame)], capture_output=True, text=True, env=env, timeout=600)
    total = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"the cold forecast failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}")
    last = [line for line in proc.stdout.splitlines() if line.startswith("{")][-1]
    return {"total_s": total, **json.loads(last)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="contact_forecast_addon/run.py", description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=["demo", "bench"])
    ap.add_argument("--extension", help="the built extension zip to install (default: the installed one)")
    ap.add_argument("--out", required=True, help="folder for the .blend, renders and reports")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--runs", type=int, default=7, help="bench: warm forecasts timed")
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    opts = ap.parse_args(argv)
    os.makedirs(opts.out, exist_ok=True)
    os.environ["OMP_NUM_THREADS"] = str(opts.threads)
    batch.isolate_user_resources(os.path.join(opts.out, "blender_user"), os.environ)
    return demo(opts) if opts.what == "demo" else bench(opts)


if __name__ == "__main__":
    sys.exit(main())
