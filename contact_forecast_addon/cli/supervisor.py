"""The batch's supervisor: one worker process per file, --jobs of them at once, each stopped after
--timeout; one JSON report line per file on stdout, a summary line, and the exit code.

A worker is the batch script again (contact_forecast_addon/batch.py --worker JOB.json), under the same
Python or the same Blender as the supervisor, so a crash, a timeout or a corrupt file never stops the
others. The job and the worker's result travel as JSON files in a temporary folder.
"""
from __future__ import annotations

import concurrent.futures
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time

from .arguments import PROG, parse_options
from .blender_setup import blender_binary, isolate_user_resources, script_arguments
from .problems import EXIT_FAILED, EXIT_OK, EXIT_USAGE, UsageError
from .worker import run_worker

# The batch script a worker runs: it puts the folder above the add-on package on sys.path.
BATCH_SCRIPT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "batch.py")
_LOG_TAIL = 15          # lines of a crashed worker's output quoted in its error


def worker_command(job_path: str, threads: int) -> list[str]:
    """The command line of the worker process for one job: Blender in the background, or this Python."""
    binary = blender_binary()
    if binary:
        return [binary, "--background", "-noaudio", "--threads", str(threads), "--python-exit-code", "1",
                "--python", BATCH_SCRIPT, "--", "--worker", job_path]
    return [sys.executable, BATCH_SCRIPT, "--worker", job_path]


def worker_environment(opts, job_dir: str) -> dict:
    """The worker's environment: its thread count, and with --extension a user folder of its own."""
    env = dict(os.environ)
    env["OMP_NUM_THREADS"] = env["MKL_NUM_THREADS"] = str(opts.threads)     # read by PyTorch at import
    if opts.extension:
        isolate_user_resources(os.path.join(job_dir, "blender_user"), env)
    return env


def _describe_exit(code: int) -> str:
    if code < 0:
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
    """The report line of one input before its worker ran: failed, with nothing found yet."""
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
    """Process every input, --jobs at once; prints each report as it finishes, then the summary."""
    start = time.perf_counter()
    lock = threading.Lock()
    setup_failure: list = []
    reports = []

    def process_and_print(index):
        report = process_file(opts, index, workdir, setup_failure)
        with lock:
            reports.append(report)
            print(json.dumps(report), flush=True)
            if report["status"] != "ok":
                print(f"{PROG}: {report['error']}", file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory(prefix="contact-forecast-batch-") as workdir:
        with concurrent.futures.ThreadPoolExecutor(max_workers=opts.jobs) as pool:
            for future in [pool.submit(process_and_print, i) for i in range(len(opts.inputs))]:
                future.result()
    ok = sum(r["status"] == "ok" for r in reports)
    print(json.dumps({"summary": {"files": len(reports), "ok": ok, "failed": len(reports) - ok,
                                  "seconds": round(time.perf_counter() - start, 3)}}), flush=True)
    return EXIT_OK if ok == len(reports) else EXIT_FAILED


def main(argv: list[str] | None = None) -> int:
    """The batch command: `--worker JOB.json` runs one job (inside a worker process), anything else is
    a batch. Returns the exit code: 0 all files succeeded, 1 some failed, 2 a usage error."""
    argv = script_arguments() if argv is None else list(argv)
    if argv[:1] == ["--worker"] and len(argv) == 2:
        return run_worker(argv[1])
    try:
        opts = parse_options(argv)
    except UsageError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    return run_batch(opts)
