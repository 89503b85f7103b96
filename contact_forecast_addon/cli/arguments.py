"""The batch command's arguments: the parser, the input files and where each one's copy goes, and the
checks that turn bad options into a usage error (exit 2) before any file is touched.

The forecast options come from the one table of settings (contact_forecast_addon/settings.py);
the options here are the batch's own: files, armature, frame, processes, the extension and rendering.
"""
from __future__ import annotations

import argparse
import glob
import importlib.util
import math
import os
import re
import sys
import tomllib
import zipfile

from .. import settings
from .blender_setup import EXTENSION_ID, blender_binary
from .problems import UsageError

PROG = "contact_forecast batch"
DEFAULT_OUT = "{dir}/{stem}_forecast.blend"
ENGINES = ("WORKBENCH", "CYCLES", "EEVEE")
_ENGINE_NAMES = {"WORKBENCH": "WORKBENCH", "BLENDER_WORKBENCH": "WORKBENCH", "CYCLES": "CYCLES",
                 "EEVEE": "EEVEE", "BLENDER_EEVEE": "EEVEE", "BLENDER_EEVEE_NEXT": "EEVEE"}
_RENDER_OPTIONS = {"--engine": "engine", "--frames": "render_frames", "--resolution": "resolution",
                   "--samples": "samples"}
_FRAME_ITEM = re.compile(r"(-?\d+)(?:-(-?\d+))?(?::(\d+))?")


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
    """[width, height] in pixels from WIDTHxHEIGHT."""
    m = re.fullmatch(r"(\d+)[xX](\d+)", text.strip())
    if not m or not (1 <= int(m.group(1)) <= 16384 and 1 <= int(m.group(2)) <= 16384):
        raise argparse.ArgumentTypeError(f"{text!r} is not a resolution: write WIDTHxHEIGHT in pixels, e.g. 640x360")
    return [int(m.group(1)), int(m.group(2))]


def _positive(kind):
    def parse_positive(text):
        try:
            value = kind(text)
        except ValueError:
            value = 0
        if not 0 < value < math.inf:    # NaN fails this too
            raise argparse.ArgumentTypeError(f"{text!r} must be a positive, finite number")
        return value
    return parse_positive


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
    p.add_argument("--frame", type=int, help="the last observed frame; default: the file's current frame")
    p.add_argument("--threads", type=_positive(int),
                   help="CPU threads per file (PyTorch and rendering); default: the cores divided among --jobs")
    p.add_argument("--jobs", type=_positive(int), default=1, help="files processed at once (default 1)")
    p.add_argument("--timeout", type=_positive(float), metavar="SECONDS",
                   help="stop a file that takes longer than this (default: no limit)")
    p.add_argument("--extension", metavar="ZIP",
                   help="the built extension zip: installed for this run into a temporary Blender user folder; "
                        "default: the Contact Forecast installed in this Blender")
    p.add_argument("--verbose", action="store_true", help="copy each worker's Blender output to stderr")
    settings.add_arguments(p.add_argument_group(
        "forecast settings (unset: the add-on's defaults and preferences)"))
    render = p.add_argument_group("rendering (after the copy is saved)")
    render.add_argument("--render", action="store_true", help="render PNG frames next to each output")
    render.add_argument("--engine", type=engine_name, metavar="ENGINE",
                        help="WORKBENCH (default), CYCLES (on the CPU) or EEVEE (needs OpenGL; slow without a GPU)")
    render.add_argument("--frames", dest="render_frames", type=frame_spec, metavar="SPEC",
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


def _forecast_settings(opts) -> dict:
    """The forecast settings given on the command line, with the files they name made absolute
    (the worker runs elsewhere); those not given are left to the API's defaults."""
    given = settings.from_arguments(opts)
    for name, value in given.items():
        setting = settings.BY_NAME[name]
        if setting.file_path:
            given[name] = _existing_file(setting.flag, value)
    joint_map = given.get("joint_map", "")
    if joint_map.lower().endswith(".json") or "/" in joint_map or os.sep in joint_map:
        given["joint_map"] = _existing_file("--joint-map", joint_map)
    return {k: v for k, v in given.items() if v is not None}


def parse_options(argv: list[str]) -> argparse.Namespace:
    """The checked options, with inputs, outputs, forecast settings and render settings resolved."""
    opts = build_parser().parse_args(argv)
    if not opts.render:
        given = [flag for flag, dest in _RENDER_OPTIONS.items() if getattr(opts, dest) is not None]
        if given:
            raise UsageError(f"{', '.join(given)} only apply with --render")
    if not blender_binary() and importlib.util.find_spec("bpy") is None:
        raise UsageError(f"this Python ({sys.executable}) has no bpy module: run the batch with the Python "
                         f"that has the bpy wheel (pip install bpy), or under Blender: "
                         f"blender -b --python batch.py -- ARGS")
    opts.inputs = collect_inputs(opts.inputs)
    opts.outputs = plan_outputs(opts.inputs, opts.out)
    opts.extension = _check_extension_zip(opts.extension)
    opts.settings = _forecast_settings(opts)
    opts.threads = opts.threads or max(1, (os.cpu_count() or 1) // opts.jobs)
    opts.render_settings = None if not opts.render else {
        "engine": opts.engine or "WORKBENCH", "frames": opts.render_frames or {"forecast_step": 1},
        "resolution": opts.resolution, "samples": opts.samples}
    return opts
