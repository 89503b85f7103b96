"""The batch command: forecast many .blend files headless, for pipelines.

Under the bpy module (the Python that has the bpy wheel and torch)::

    python contact_forecast_addon/batch.py 'shots/*.blend' --out results/ \\
        --extension dist/contact_forecast-0.1.0.zip

Under Blender, with the extension installed and enabled::

    blender -b --python contact_forecast_addon/batch.py -- 'shots/*.blend' --out results/

Every file is processed by a worker process of its own (this script again, with --worker), so a crash,
a timeout or a corrupt file never stops the others, and --jobs runs several at once. A worker opens
the file, forecasts one armature with the add-on's API (`contact_forecast.forecast`), saves a copy
with relative paths remapped, and optionally renders PNG frames. stdout carries one JSON line per file
and a closing summary line; the exit code is 0 when every file succeeded, 1 when some failed, 2 for a
usage error (nothing was processed).

This file is plain Python when imported (no bpy, no relative imports), so it runs as a script.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import glob
import importlib
import importlib.util
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
import tomllib
import traceback
import zipfile

PROG = "contact_forecast batch"
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
EXTENSION_ID = "contact_forecast"       # the manifest's id: the add-on loads as bl_ext.<repository>.contact_forecast
API_MODULE = "contact_forecast"         # the API's alias while the add-on is enabled (see __init__.py)
INSTALL_REPOSITORY = "user_default"
DEFAULT_OUT = "{dir}/{stem}_forecast.blend"
DEVICES = ("auto", "cpu", "cuda", "mps")
ENGINES = ("WORKBENCH", "CYCLES", "EEVEE")
_ENGINE_NAMES = {"WORKBENCH": "WORKBENCH", "BLENDER_WORKBENCH": "WORKBENCH", "CYCLES": "CYCLES",
                 "EEVEE": "EEVEE", "BLENDER_EEVEE": "EEVEE", "BLENDER_EEVEE_NEXT": "EEVEE"}
# Overrides that would win over BLENDER_USER_RESOURCES, where --extension installs the add-on.
_USER_PATH_OVERRIDES = ("BLENDER_USER_CONFIG", "BLENDER_USER_SCRIPTS", "BLENDER_USER_DATAFILES",
                        "BLENDER_USER_EXTENSIONS")
_LOG_TAIL = 15          # lines of a crashed worker's output quoted in its error


class UsageError(Exception):
    """Bad arguments: exit 2 before any file is touched."""


class FileProblem(Exception):
    """One file failed for a reason a person can act on; the message says which file, what, and what to do."""


class SetupProblem(FileProblem):
    """The environment fails every file alike (the extension cannot be found or installed)."""


# -- arguments ----------------------------------------------------------------------------------------------

def engine_name(text: str) -> str:
    """WORKBENCH, CYCLES or EEVEE, from any spelling users write (BLENDER_EEVEE_NEXT, eevee, ...)."""
    name = _ENGINE_NAMES.get(text.strip().upper())
    if name is None:
        raise argparse.ArgumentTypeError(f"unknown render engine {text!r}: choose {', '.join(ENGINES)}")
    return name


def engine_identifier(engine: str, version: tuple) -> str:
    """Blender's identifier of a render engine: EEVEE is BLENDER_EEVEE_NEXT in 4.2-4.5, BLENDER_EEVEE in 5.0+."""
    if engine == "EEVEE":
        return "BLENDER_EEVEE" if tuple(version[:2]) >= (5, 0) else "BLENDER_EEVEE_NEXT"
    return {"WORKBENCH": "BLENDER_WORKBENCH", "CYCLES": "CYCLES"}[engine]


_FRAME_ITEM = re.compile(r"(-?\d+)(?:-(-?\d+))?(?::(\d+))?")


def frame_spec(text: str) -> dict:
    """Which frames to render: {"forecast_step": S} for `forecast` or `forecast:S` (every S-th keyed
    frame), else {"frames": [...]} for scene frames written `N`, `A-B` or `A-B:STEP`, comma separated."""
    text = text.strip()
    m = re.fullmatch(r"forecast(?::(\d+))?", text, re.IGNORECASE)
    if m:
        step = int(m.group(1) or 1)
        if step < 1:
            raise argparse.ArgumentTypeError("the step of 'forecast:STEP' must be 1 or more")
        return {"forecast_step": step}
    frames = set()
    for item in text.split(","):
        m = _FRAME_ITEM.fullmatch(item.strip())
        if not m:
            raise argparse.ArgumentTypeError(
                f"{item.strip()!r} is not a frame: write 'forecast' (every forecast frame), 'forecast:10', "
                f"or scene frames such as 61, 61-120 or 61-120:10, comma separated")
        first = int(m.group(1))
        last = int(m.group(2)) if m.group(2) is not None else first
        step = int(m.group(3) or 1)
        if last < first or step < 1:
            raise argparse.ArgumentTypeError(
                f"{item.strip()!r}: a range goes from low to high, with a step of 1 or more")
        frames.update(range(first, last + 1, step))
    return {"frames": sorted(frames)}


def resolution(text: str) -> list:
    m = re.fullmatch(r"(\d+)[xX](\d+)", text.strip())
    if not m or not (1 <= int(m.group(1)) <= 16384 and 1 <= int(m.group(2)) <= 16384):
        raise argparse.ArgumentTypeError(f"{text!r} is not a resolution: write WIDTHxHEIGHT in pixels, e.g. 640x360")
    return [int(m.group(1)), int(m.group(2))]


def _positive(kind):
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            value = 0
        if value <= 0:
            raise argparse.ArgumentTypeError(f"{text!r} must be a positive number")
        return value
    return parse


class _Parser(argparse.ArgumentParser):
    def error(self, message):           # a usage error is reported by main(), the same under Blender
        raise UsageError(f"{message} (see --help)")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description=(
        "Forecast the next seconds of a character's motion in many .blend files and save each result as a "
        "copy. Prints one JSON line per file and a summary line; exits 0 when all succeeded, 1 when some "
        "failed, 2 for a usage error."))
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help=".blend files, folders of them, or glob patterns (quote them: 'shots/**/*.blend')")
    p.add_argument("--out", metavar="FOLDER|PATTERN",
                   help="a folder (FOLDER/<name>.blend), a pattern with {stem} (the input's name without .blend) "
                        "and {dir} (its folder), or one .blend file for one input; default: " + DEFAULT_OUT)
    p.add_argument("--overwrite", action="store_true", help="replace outputs and renders that exist already")
    p.add_argument("--armature", metavar="NAME",
                   help="the armature to forecast; default: the one armature in the scene with a joint map")
    p.add_argument("--joint-map", default="AUTO", metavar="PRESET|FILE.json",
                   help="the joint map: AUTO (detected from bone names), a preset id or a JSON file")
    p.add_argument("--frame", type=int, help="the last observed frame; default: the file's current frame")
    p.add_argument("--forecast-frames", type=int, default=0, metavar="N",
                   help="forecast frames to key (at the model's 30 fps); default: all of them")
    p.add_argument("--no-contact-empties", dest="contact_empties", action="store_const", const=False,
                   help="make no contact-point empties")
    p.add_argument("--no-contact-preview", dest="contact_preview", action="store_const", const=False,
                   help="make no contact-map preview object")
    p.add_argument("--preview-joint", metavar="JOINT",
                   help="the model joint whose contact map the preview shows (e.g. left_foot); default: all joints")
    p.add_argument("--contact-weights", metavar="FILE", help="contact network weights (.safetensors)")
    p.add_argument("--motion-weights", metavar="FILE", help="motion network weights (.safetensors)")
    p.add_argument("--device", type=str.lower, choices=DEVICES,
                   help="where the networks run; default: the add-on's preferences")
    p.add_argument("--threads", type=_positive(int),
                   help="CPU threads per file (PyTorch and rendering); default: the cores divided among --jobs")
    p.add_argument("--seed", type=int, default=0, help="the same file and seed give the same keys (default 0)")
    p.add_argument("--jobs", type=_positive(int), default=1, help="files processed at once (default 1)")
    p.add_argument("--timeout", type=_positive(float), metavar="SECONDS",
                   help="stop a file that takes longer than this (default: no limit)")
    p.add_argument("--extension", metavar="ZIP",
                   help="the built extension zip: installed for this run into a temporary Blender user folder; "
                        "default: the Contact Forecast installed in this Blender")
    p.add_argument("--verbose", action="store_true", help="copy each worker's Blender output to stderr")
    render = p.add_argument_group("rendering (after the copy is saved)")
    render.add_argument("--render", action="store_true", help="render PNG frames next to each output")
    render.add_argument("--engine", type=engine_name, metavar="ENGINE",
                        help="WORKBENCH (default), CYCLES (on the CPU) or EEVEE (needs OpenGL; slow without a GPU)")
    render.add_argument("--frames", type=frame_spec, metavar="SPEC",
                        help="'forecast' (default: every forecast frame), 'forecast:STEP', or scene frames "
                             "such as 61-120:10,150")
    render.add_argument("--resolution", type=resolution, metavar="WxH", help="default: the file's resolution")
    render.add_argument("--samples", type=_positive(int), help="Cycles or EEVEE samples; default: the file's")
    return p


def collect_inputs(patterns: list[str]) -> list[str]:
    """The .blend files the arguments name, in argument order (sorted within a pattern or folder), once each."""
    found, seen = [], set()
    for pattern in patterns:
        if any(c in pattern for c in "*?["):
            matches = sorted(m for m in glob.glob(pattern, recursive=True)
                             if m.lower().endswith(".blend") and os.path.isfile(m))
            if not matches:
                raise UsageError(f"{pattern!r} matched no .blend files")
        elif os.path.isdir(pattern):
            matches = sorted(os.path.join(pattern, n) for n in os.listdir(pattern)
                             if n.lower().endswith(".blend") and os.path.isfile(os.path.join(pattern, n)))
            if not matches:
                raise UsageError(f"the folder {pattern} holds no .blend files")
        elif os.path.isfile(pattern):
            matches = [pattern]
        else:
            raise UsageError(f"{pattern}: no such file or folder")
        for path in matches:
            key = os.path.realpath(path)
            if key not in seen:
                seen.add(key)
                found.append(os.path.normpath(path))
    return found


def plan_outputs(inputs: list[str], out: str | None) -> list[str]:
    """Where each input's copy is saved; refuses collisions and outputs that are inputs."""
    pattern = out or DEFAULT_OUT
    if "{" not in pattern:
        if pattern.lower().endswith(".blend"):
            if len(inputs) > 1:
                raise UsageError(f"--out {out} names one file, but {len(inputs)} inputs matched: give a folder, "
                                 f"or a pattern such as results/{{stem}}_forecast.blend")
        else:
            pattern = os.path.join(pattern, "{stem}.blend")
    outputs = []
    for path in inputs:
        stem = os.path.splitext(os.path.basename(path))[0]
        try:
            name = pattern.format(stem=stem, dir=os.path.dirname(path) or ".")
        except (KeyError, IndexError, ValueError) as e:
            raise UsageError(f"--out {pattern!r} cannot be filled in ({e}): its placeholders can be {{stem}} "
                             f"(the input's name without .blend) and {{dir}} (the input's folder)") from None
        if not name.lower().endswith(".blend"):
            raise UsageError(f"--out {pattern!r} gives {name!r} for {path}: an output must end in .blend")
        outputs.append(os.path.normpath(name))
    inputs_real = {os.path.realpath(p) for p in inputs}
    claimed = {}
    for path, output in zip(inputs, outputs):
        real = os.path.realpath(output)
        if real in inputs_real:
            raise UsageError(f"{path} would be saved as {output}, which is an input: the batch never writes "
                             f"over its inputs; choose another --out")
        if real in claimed:
            raise UsageError(f"{claimed[real]} and {path} would both be saved as {output}: use a --out pattern "
                             f"with {{dir}}, such as {{dir}}/{{stem}}_forecast.blend")
        claimed[real] = path
    return outputs


def _existing_file(option: str, path: str | None) -> str | None:
    if not path:
        return None
    if not os.path.isfile(path):
        raise UsageError(f"{option} {path}: no such file")
    return os.path.abspath(path)


def _check_extension_zip(path: str | None) -> str | None:
    path = _existing_file("--extension", path)
    if path is None:
        return None
    try:
        with zipfile.ZipFile(path) as archive:
            names = [n for n in archive.namelist() if n.rstrip("/").split("/")[-1] == "blender_manifest.toml"
                     and n.count("/") <= 1]
            data = tomllib.loads(archive.read(names[0]).decode("utf-8")) if names else {}
    except (zipfile.BadZipFile, tomllib.TOMLDecodeError, UnicodeDecodeError, OSError) as e:
        raise UsageError(f"--extension {path} is not a readable extension zip ({e}): build one with "
                         f"make extension") from None
    if data.get("id") != EXTENSION_ID:
        raise UsageError(f"--extension {path} is not the Contact Forecast extension (manifest id "
                         f"{data.get('id')!r}): build it with make extension (dist/contact_forecast-<version>.zip)")
    return path


def parse_options(argv: list[str]) -> argparse.Namespace:
    """The checked options, with inputs, outputs, forecast settings and render settings resolved."""
    opts = build_parser().parse_args(argv)
    if not opts.render:
        given = [f"--{n}" for n in ("engine", "frames", "resolution", "samples") if getattr(opts, n) is not None]
        if given:
            raise UsageError(f"{', '.join(given)} only apply with --render")
    if opts.forecast_frames < 0:
        raise UsageError(f"--forecast-frames must be 0 (all) or more (got {opts.forecast_frames})")
    if not _blender_binary() and importlib.util.find_spec("bpy") is None:
        raise UsageError(f"this Python ({sys.executable}) has no bpy module: run the batch with the Python "
                         f"that has the bpy wheel (pip install bpy), or under Blender: "
                         f"blender -b --python batch.py -- ARGS")
    opts.inputs = collect_inputs(opts.inputs)
    opts.outputs = plan_outputs(opts.inputs, opts.out)
    opts.extension = _check_extension_zip(opts.extension)
    joint_map = opts.joint_map
    if joint_map.lower().endswith(".json") or "/" in joint_map or os.sep in joint_map:
        joint_map = _existing_file("--joint-map", joint_map)
    settings = {"joint_map": joint_map, "frames": opts.forecast_frames, "seed": opts.seed,
                "contact_weights": _existing_file("--contact-weights", opts.contact_weights),
                "motion_weights": _existing_file("--motion-weights", opts.motion_weights),
                "device": opts.device, "contact_empties": opts.contact_empties,
                "contact_preview": opts.contact_preview, "preview_joint": opts.preview_joint}
    opts.settings = {k: v for k, v in settings.items() if v is not None}   # unset: the API's defaults
    opts.threads = opts.threads or max(1, (os.cpu_count() or 1) // opts.jobs)
    opts.render_settings = None if not opts.render else {
        "engine": opts.engine or "WORKBENCH", "frames": opts.frames or {"forecast_step": 1},
        "resolution": opts.resolution, "samples": opts.samples}
    return opts


# -- the batch: one worker process per file -----------------------------------------------------------------------

def _blender_binary() -> str:
    """The Blender executable running this script, or "" under the bpy module (which has none)."""
    bpy = sys.modules.get("bpy")
    return getattr(getattr(bpy, "app", None), "binary_path", "") or ""


def script_arguments() -> list[str]:
    """This script's own arguments: under Blender, those after `--`."""
    if _blender_binary():
        return sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    return sys.argv[1:]


def worker_command(job_path: str, threads: int) -> list[str]:
    script = os.path.abspath(__file__)
    binary = _blender_binary()
    if binary:
        return [binary, "--background", "-noaudio", "--threads", str(threads), "--python-exit-code", "1",
                "--python", script, "--", "--worker", job_path]
    return [sys.executable, script, "--worker", job_path]


def worker_environment(opts, job_dir: str) -> dict:
    env = dict(os.environ)
    env["OMP_NUM_THREADS"] = env["MKL_NUM_THREADS"] = str(opts.threads)     # read by PyTorch at import
    if opts.extension:
        isolate_user_resources(os.path.join(job_dir, "blender_user"), env)
    return env


def isolate_user_resources(folder: str, env: dict) -> None:
    """Point Blender's user folders (preferences, extensions) in `env` at `folder`, so installing the
    extension there never touches the user's own Blender. Must be set before bpy is imported."""
    for name in _USER_PATH_OVERRIDES:
        env.pop(name, None)
    env["BLENDER_USER_RESOURCES"] = os.path.abspath(folder)


def _describe_exit(code: int) -> str:
    if code < 0:
        import signal

        try:
            return f"was killed by signal {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with code {code}"


def _tail(log: str) -> str:
    lines = [line for line in log.splitlines() if line.strip()]
    return "\n".join(lines[-_LOG_TAIL:])


def _modified(path: str):
    try:
        return os.stat(path).st_mtime_ns
    except OSError:
        return None


def new_report(name: str) -> dict:
    return {"input": name, "output": None, "status": "failed", "error": None, "armature": None, "frame": None,
            "frames_keyed": 0, "contacts_found": 0, "renders": [], "warnings": [], "timings": {},
            "forecast_steps": {}}


def process_file(opts, index: int, workdir: str, setup_failure: list) -> dict:
    """Run one file in a worker process; returns its report line."""
    name, output = opts.inputs[index], opts.outputs[index]
    report = new_report(name)
    start = time.perf_counter()
    if setup_failure:
        report["error"] = f"{name}: not processed, because {setup_failure[0]}"
        return report
    if os.path.exists(output) and not opts.overwrite:
        report["error"] = (f"{name}: its output {output} exists already: pass --overwrite to replace it, "
                           f"or choose another --out")
        return report
    job_dir = os.path.join(workdir, f"file{index}")
    os.makedirs(job_dir)
    job = {"name": name, "input": os.path.abspath(name), "output_name": output, "output": os.path.abspath(output),
           "overwrite": opts.overwrite, "armature": opts.armature, "frame": opts.frame, "settings": opts.settings,
           "render": opts.render_settings, "threads": opts.threads, "extension": opts.extension,
           "result": os.path.join(job_dir, "result.json")}
    job_path = os.path.join(job_dir, "job.json")
    with open(job_path, "w") as fh:
        json.dump(job, fh)
    timed_out, before = False, _modified(output)
    try:
        proc = subprocess.run(worker_command(job_path, opts.threads), env=worker_environment(opts, job_dir),
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                              text=True, errors="replace", timeout=opts.timeout)
        log, code = proc.stdout, proc.returncode
    except subprocess.TimeoutExpired as e:
        timed_out, code = True, None
        log = (e.output or b"").decode("utf-8", "replace") if isinstance(e.output, bytes) else (e.output or "")
    if opts.verbose and log:
        sys.stderr.write("".join(f"[{name}] {line}\n" for line in log.splitlines()))
    if os.path.isfile(job["result"]):
        with open(job["result"]) as fh:
            result = json.load(fh)
        problem = result.pop("setup_problem", None)
        if problem:
            setup_failure.append(problem)
        report.update(result)
    elif timed_out:
        saved = f"; its forecast was saved as {output} before that" if _modified(output) != before else ""
        report["error"] = (f"{name}: stopped after {opts.timeout:g} s (--timeout){saved}: allow more time "
                           f"with a larger --timeout")
    else:
        report["error"] = (f"{name}: Blender {_describe_exit(code)} while processing it, before reporting a "
                           f"result. Its last output:\n{_tail(log)}")
    try:
        os.remove(os.path.abspath(output) + "@")     # Blender's temporary file, left by a killed save
    except OSError:
        pass
    report["timings"]["total"] = round(time.perf_counter() - start, 4)
    return report


def run_batch(opts) -> int:
    start = time.perf_counter()
    lock = threading.Lock()
    setup_failure: list = []
    reports = []

    def run(index):
        report = process_file(opts, index, workdir, setup_failure)
        with lock:
            reports.append(report)
            print(json.dumps(report), flush=True)
            if report["status"] != "ok":
                print(f"{PROG}: {report['error']}", file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory(prefix="contact-forecast-batch-") as workdir:
        with concurrent.futures.ThreadPoolExecutor(max_workers=opts.jobs) as pool:
            for future in [pool.submit(run, i) for i in range(len(opts.inputs))]:
                future.result()
    ok = sum(r["status"] == "ok" for r in reports)
    print(json.dumps({"summary": {"files": len(reports), "ok": ok, "failed": len(reports) - ok,
                                  "seconds": round(time.perf_counter() - start, 3)}}), flush=True)
    return EXIT_OK if ok == len(reports) else EXIT_FAILED


def main(argv: list[str] | None = None) -> int:
    argv = script_arguments() if argv is None else list(argv)
    if argv[:1] == ["--worker"] and len(argv) == 2:
        return run_worker(argv[1])
    try:
        opts = parse_options(argv)
    except UsageError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    return run_batch(opts)


# -- the worker: one file, inside Blender ---------------------------------------------------------------------------

def run_worker(job_path: str) -> int:
    """Process the job in `job_path` and write its result; the exit code says only whether that was written."""
    with open(job_path) as fh:
        job = json.load(fh)
    result = {"status": "failed", "timings": {}}
    start = time.perf_counter()
    try:
        _process(job, result)
        result["status"] = "ok"
    except SetupProblem as e:
        result["error"] = f"{job['name']}: {e}"
        result["setup_problem"] = str(e)        # the batch stops starting files: each would fail alike
    except FileProblem as e:
        result["error"] = str(e)
    except Exception as e:           # a bug: the traceback goes to the worker's output (--verbose)
        traceback.print_exc()
        result["error"] = (f"{job['name']}: unexpected {type(e).__name__}: {e} (run with --verbose for the "
                           f"traceback, and please report it)")
    result["timings"]["worker"] = round(time.perf_counter() - start, 4)
    with open(job["result"], "w") as fh:
        json.dump(result, fh)
    return 0


def _process(job: dict, result: dict) -> None:
    timings, name = result["timings"], job["name"]

    def lap(step, since):
        timings[step] = round(time.perf_counter() - since, 4)
        return time.perf_counter()

    t = time.perf_counter()
    import bpy

    api = load_api(bpy, job["extension"])
    t = lap("startup", t)
    _open(bpy, job["input"], name)
    t = lap("open", t)
    scene = bpy.context.scene
    if job["render"] and scene.camera is None:
        raise FileProblem(f"{name}: scene {scene.name!r} has no camera to render from: set Scene › Camera in the "
                          f"file, or run without --render")
    try:
        armature = job["armature"] or _find_armature(bpy, api, job["settings"].get("joint_map", "AUTO"), name)
        forecast = api.forecast(bpy.context, armature, job["frame"], settings=api.ForecastSettings(**job["settings"]))
    except api.ForecastError as e:
        raise FileProblem(f"{name}: {e}") from None
    t = lap("forecast", t)
    result.update(armature=forecast.armature, frame=forecast.frame, frames_keyed=len(forecast.frames),
                  contacts_found=forecast.contacts_found, warnings=list(forecast.warnings),
                  forecast_steps={k: round(float(v), 4) for k, v in forecast.timings.items()})
    targets = _render_targets(job, forecast)
    if not job["overwrite"]:            # checked again here: the batch's own check ran before the forecast
        paths = [(job["output_name"], job["output"])] + [(shown, path) for shown, path, _ in targets]
        existing = [shown for shown, path in paths if os.path.exists(path)]
        if existing:
            more = f" (and {len(existing) - 1} more)" if len(existing) > 1 else ""
            raise FileProblem(f"{name}: {existing[0]}{more} exists already: pass --overwrite to replace it, "
                              f"or choose another --out")
    _save_copy(bpy, job["output"], name)
    result["output"] = job["output_name"]
    t = lap("save", t)
    if job["render"]:
        result["renders"] = []
        _render(bpy, job, targets, result["renders"])
        lap("render", t)


def _blender_message(error: Exception) -> str:
    """An operator's RuntimeError as one sentence ("Error: ..." and the trailing newline dropped)."""
    text = str(error).strip()
    return text[len("Error: "):] if text.startswith("Error: ") else text


def load_api(bpy, extension: str | None):
    """The add-on's API module (`import contact_forecast`), after installing `extension` into this
    worker's private user folder, or enabling the Contact Forecast installed in this Blender."""
    module = _install(bpy, extension) if extension else _enable_installed(bpy)
    try:
        return importlib.import_module(API_MODULE)
    except ImportError as e:
        raise SetupProblem(f"{module} is enabled, but its API ({API_MODULE}) cannot be imported: {e}") from None


def _install(bpy, zip_path: str) -> str:
    module = f"bl_ext.{INSTALL_REPOSITORY}.{EXTENSION_ID}"
    try:
        bpy.ops.extensions.package_install_files(filepath=zip_path, repo=INSTALL_REPOSITORY, enable_on_install=True)
    except RuntimeError as e:
        raise SetupProblem(f"--extension {zip_path} could not be installed: {_blender_message(e)}") from None
    if module not in bpy.context.preferences.addons:
        raise SetupProblem(f"--extension {zip_path} was installed but {module} did not enable: run with --verbose "
                           f"to see Blender's output")
    return module


def _enable_installed(bpy) -> str:
    prefs = bpy.context.preferences
    for addon in prefs.addons:
        if addon.module.startswith("bl_ext.") and addon.module.rsplit(".", 1)[-1] == EXTENSION_ID:
            return addon.module
    here = os.path.realpath(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    found = []
    for repo in prefs.extensions.repos:
        folder = os.path.join(repo.directory, EXTENSION_ID)
        if repo.enabled and os.path.isfile(os.path.join(folder, "blender_manifest.toml")):
            found.append((os.path.realpath(folder) == here, f"bl_ext.{repo.module}.{EXTENSION_ID}"))
    if not found:
        searched = ", ".join(r.directory for r in prefs.extensions.repos if r.enabled)
        raise SetupProblem(
            f"Contact Forecast is not installed in this Blender {bpy.app.version_string} (searched {searched}): "
            f"install it with Edit › Preferences › Get Extensions › Install from Disk, or pass --extension "
            f"with the built zip (make extension writes dist/{EXTENSION_ID}-<version>.zip)")
    module = max(found)[1]          # the installed copy this script belongs to, if it is one
    try:
        bpy.ops.preferences.addon_enable(module=module)
    except RuntimeError as e:
        raise SetupProblem(f"Contact Forecast ({module}) could not be enabled: {_blender_message(e)}") from None
    if module not in prefs.addons:
        raise SetupProblem(f"Contact Forecast ({module}) did not enable: run with --verbose to see Blender's output")
    return module


def _open(bpy, path: str, name: str) -> None:
    try:
        bpy.ops.wm.open_mainfile(filepath=path, load_ui=False)
    except RuntimeError as e:
        major_minor = ".".join(str(v) for v in bpy.app.version[:2])
        raise FileProblem(f"{name}: Blender {bpy.app.version_string} cannot open it ({_blender_message(e)}). "
                          f"Check that it is a complete .blend file, saved by Blender {major_minor} or older") from None


def _find_armature(bpy, api, joint_map: str, name: str):
    """The one armature of the scene that the joint map fits."""
    scene = bpy.context.scene
    armatures = [obj for obj in scene.objects if obj.type == 'ARMATURE']
    if not armatures:
        raise FileProblem(f"{name}: scene {scene.name!r} has no armature to forecast: add the character's rig, "
                          f"or choose another file")
    fitting, reasons = [], []
    for obj in armatures:
        try:
            api.resolve_joint_map(obj, joint_map)
        except api.ForecastError as e:
            reasons.append(str(e))
        else:
            fitting.append(obj)
    if len(fitting) == 1:
        return fitting[0]
    if fitting:
        names = ", ".join(repr(obj.name) for obj in fitting)
        raise FileProblem(f"{name}: several armatures fit a joint map ({names}): choose one with --armature NAME")
    raise FileProblem(f"{name}: no armature in scene {scene.name!r} fits a joint map. {' '.join(reasons)} "
                      f"Pass --joint-map with a JSON file that names the rig's bones, and --armature NAME")


def _render_targets(job: dict, forecast) -> list:
    """(shown path, absolute path, frame) of every PNG to render: <output stem>_frames/<frame>.png."""
    if not job["render"]:
        return []
    spec = job["render"]["frames"]
    if "forecast_step" in spec:
        frames = [int(round(f)) for f in forecast.frames[::spec["forecast_step"]]]
    else:
        frames = spec["frames"]
    folder_shown = os.path.splitext(job["output_name"])[0] + "_frames"
    folder = os.path.splitext(job["output"])[0] + "_frames"
    return [(os.path.join(folder_shown, f"{f:04d}.png"), os.path.join(folder, f"{f:04d}.png"), f) for f in frames]


def _save_copy(bpy, path: str, name: str) -> None:
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        bpy.ops.wm.save_as_mainfile(filepath=path, copy=True, relative_remap=True)
    except (RuntimeError, OSError) as e:
        raise FileProblem(f"{name}: saving {path} failed ({_blender_message(e)}): check that the folder is "
                          f"writable and has space") from None


def _render(bpy, job: dict, targets: list, written: list) -> None:
    """Render the targets with the job's engine, resolution and samples; `written` grows as PNGs appear."""
    name, render = job["name"], job["render"]
    scene = bpy.context.scene
    engine = render["engine"]
    scene.render.engine = engine_identifier(engine, bpy.app.version)
    if engine == "CYCLES":
        scene.cycles.device = 'CPU'
    if render["samples"]:
        if engine == "CYCLES":
            scene.cycles.samples = render["samples"]
        elif engine == "EEVEE":
            scene.eevee.taa_render_samples = render["samples"]
    if render["resolution"]:
        scene.render.resolution_x, scene.render.resolution_y = render["resolution"]
        scene.render.resolution_percentage = 100
    scene.render.threads_mode = 'FIXED'
    scene.render.threads = job["threads"]
    scene.render.image_settings.file_format = 'PNG'
    for shown, path, frame in targets:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        scene.frame_set(frame)
        scene.render.filepath = path
        try:
            bpy.ops.render.render(write_still=True)
        except RuntimeError as e:
            raise FileProblem(f"{name}: rendering frame {frame} with {engine} failed ({_blender_message(e)}); "
                              f"the forecast was saved as {job['output_name']}") from None
        if not os.path.isfile(path):
            raise FileProblem(f"{name}: rendering frame {frame} with {engine} wrote no {shown}; the forecast was "
                              f"saved as {job['output_name']}")
        written.append(shown)


if __name__ == "__main__":
    if sys.path and os.path.realpath(sys.path[0]) == os.path.dirname(os.path.realpath(__file__)):
        del sys.path[0]         # run as a script: the add-on's own modules must not import as top-level ones
    sys.exit(main())
