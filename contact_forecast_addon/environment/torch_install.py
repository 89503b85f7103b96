"""Installing PyTorch for the add-on, outside Blender's own site-packages (plain Python; no bpy needed).

Packages go to `<extension user folder>/python3.11/site-packages` (one folder per Python version,
since Blender 5.1+ runs Python 3.13), which the add-on puts on `sys.path` when it is enabled. pip runs
in a subprocess of Blender's own Python, so a failed install leaves Blender untouched.

Sources: a local wheel file or a folder of wheels (offline; render farms have no internet), or an
index: PyPI's default build or download.pytorch.org's CPU/CUDA builds. Online sources are refused
when Blender's online access is off.
"""
from __future__ import annotations

import importlib
import os
import re
import subprocess
import sys
from dataclasses import dataclass, field

PYPI = "https://pypi.org/simple"
INDEXES = {
    "CPU": "https://download.pytorch.org/whl/cpu",
    "CUDA": "https://download.pytorch.org/whl/cu126",
}


def python_tag() -> str:
    return f"python{sys.version_info.major}.{sys.version_info.minor}"


def packages_dir(extension_user_dir: str) -> str:
    """The Python-version-specific folder packages are installed into."""
    return os.path.join(extension_user_dir, python_tag(), "site-packages")


def activate(path: str) -> bool:
    """Put an install folder on sys.path (after everything else, so a PyTorch Blender already has
    wins). True when it exists."""
    if not os.path.isdir(path):
        return False
    if path not in sys.path:
        sys.path.append(path)
    importlib.invalidate_caches()
    return True


def deactivate(path: str) -> None:
    while path in sys.path:
        sys.path.remove(path)


@dataclass(frozen=True)
class Variant:
    id: str
    label: str
    description: str
    online: bool


def variants(platform: str = sys.platform) -> tuple[Variant, ...]:
    """The install choices for this operating system, the offline one first."""
    local = Variant("LOCAL", "From a Wheel File or Folder",
                    "Offline: a torch wheel, or a folder with torch and the wheels it needs", False)
    if platform.startswith("linux"):
        return (local,
                Variant("CPU", "CPU Build (~200 MB)", "download.pytorch.org's CPU build: runs anywhere", True),
                Variant("DEFAULT", "PyPI Default (CUDA, several GB)",
                        "PyPI's Linux torch is a CUDA build that pulls several GB of NVIDIA libraries", True))
    if platform == "win32":
        return (local,
                Variant("DEFAULT", "CPU Build (PyPI)", "PyPI's Windows torch runs on the CPU", True),
                Variant("CUDA", "CUDA Build (~2.5 GB)", "download.pytorch.org's CUDA build, for NVIDIA GPUs", True))
    return (local, Variant("DEFAULT", "PyPI Build (Apple MPS)", "PyPI's macOS torch, with Apple GPU support", True))


def pip_command(target: str, source: str, path: str = "", package: str = "torch",
                python: str = sys.executable) -> list[str]:
    """The pip command line for a source ("LOCAL", "CPU", "CUDA" or "DEFAULT")."""
    cmd = [python, "-m", "pip", "install", "--target", target, "--upgrade", "--no-input",
           "--disable-pip-version-check", "--no-warn-script-location", "--progress-bar", "off"]
    if source == "LOCAL":
        folder = path if os.path.isdir(path) else os.path.dirname(path)
        cmd += ["--no-index", "--find-links", folder, path if os.path.isfile(path) else package]
    elif source in INDEXES:
        cmd += ["--index-url", INDEXES[source], "--extra-index-url", PYPI, package]
    else:
        cmd += [package]
    return cmd


@dataclass
class InstallResult:
    ok: bool
    message: str
    log: list = field(default_factory=list)


def check_source(source: str, path: str, online_access: bool) -> str | None:
    """Why this install cannot start (None when it can)."""
    if source == "LOCAL":
        if not path:
            return "Choose a torch wheel file (.whl) or a folder of wheels to install from"
        if not os.path.exists(path):
            return f"{path}: no such file or folder"
        if os.path.isfile(path) and not path.endswith(".whl"):
            return f"{path} is not a wheel (.whl) file"
        if os.path.isdir(path) and not any(n.endswith(".whl") for n in os.listdir(path)):
            return f"The folder {path} holds no wheel (.whl) files"
        return None
    if not online_access:
        return ("Online access is off (Preferences › System › Network, or --offline-mode): allow it, or "
                "install from a local wheel file or folder")
    return None


def explain_failure(lines: list[str], source: str, path: str, package: str) -> str:
    """One plain sentence for a failed pip run."""
    text = "\n".join(lines)
    if "No module named pip" in text:
        return ("Blender's Python has no pip: install PyTorch with another Python 3.11 "
                "(pip install --target <folder> torch) and copy it into the add-on's packages folder")
    missing = re.search(r"No matching distribution found for ([A-Za-z0-9_.\-]+)", text)
    if missing:
        name = missing.group(1)
        if source == "LOCAL":
            folder = path if os.path.isdir(path) else os.path.dirname(path)
            return (f"{name} is needed but no wheel of it is in {folder}: "
                    f"put it there too (`pip download {package} --dest <folder>` fetches {package} with "
                    f"everything it needs)")
        return f"No {name} build was found for this Python ({sys.version.split()[0]}) and platform"
    if "is not a supported wheel on this platform" in text:
        return (f"The wheel is for another Python or platform; Blender's Python is {python_tag()} on "
                f"{sys.platform}: choose a wheel tagged cp{sys.version_info.major}{sys.version_info.minor}")
    if re.search(r"(Invalid wheel|BadZipFile|not a valid wheel|has an invalid wheel|Wheel .* is invalid)", text):
        return "The wheel file is damaged or not a wheel: download it again"
    if re.search(r"(No space left|Errno 28)", text):
        return "The disk is full"
    if re.search(r"(Could not fetch|Failed to establish|Max retries|Network is unreachable|Temporary failure)", text):
        return "The package index could not be reached: check the internet connection, or install from a local wheel"
    last = [ln for ln in lines if ln.strip()]
    return "pip failed: " + (last[-1].strip() if last else "no output")


class Installer:
    """One pip run in a subprocess; poll() returns the new output lines without blocking for long."""

    def __init__(self, target: str, source: str, path: str = "", package: str = "torch"):
        self.target, self.source, self.path, self.package = target, source, path, package
        self.lines: list[str] = []
        self.process: subprocess.Popen | None = None

    def start(self) -> None:
        os.makedirs(self.target, exist_ok=True)
        env = dict(os.environ, PYTHONNOUSERSITE="1", PIP_NO_INPUT="1")
        self.process = subprocess.Popen(
            pip_command(self.target, self.source, self.path, self.package), stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True, env=env, bufsize=1)

    @property
    def done(self) -> bool:
        return self.process is not None and self.process.poll() is not None

    def poll(self) -> list[str]:
        """Lines printed since the last call (reads what is there; returns [] when nothing new)."""
        import selectors

        if self.process is None or self.process.stdout is None:
            return []
        new = []
        sel = selectors.DefaultSelector()
        try:
            sel.register(self.process.stdout, selectors.EVENT_READ)
            while sel.select(timeout=0.05):
                line = self.process.stdout.readline()
                if not line:
                    break
                new.append(line.rstrip())
        except (ValueError, OSError):        # Windows pipes cannot be selected: read after exit
            if self.done:
                new = [ln.rstrip() for ln in self.process.stdout.read().splitlines()]
        finally:
            sel.close()
        self.lines.extend(new)
        return new

    def finish(self) -> InstallResult:
        if self.process is None:
            return InstallResult(False, "The install was not started")
        rest, _ = self.process.communicate()
        if rest:
            self.lines.extend(ln.rstrip() for ln in rest.splitlines())
        if self.process.returncode != 0:
            return InstallResult(False, explain_failure(self.lines, self.source, self.path, self.package), self.lines)
        return verify(self.target, self.package, self.lines)

    def cancel(self) -> None:
        if self.process is not None and not self.done:
            self.process.terminate()


def verify(target: str, package: str, log: list | None = None) -> InstallResult:
    """Import the package from `target` in a fresh Python: the install only counts if that works."""
    code = (f"import sys; sys.path.insert(0, {target!r}); import {package} as m; "
            f"print(getattr(m, '__version__', ''))")
    env = dict(os.environ, PYTHONNOUSERSITE="1")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    log = list(log or [])
    if proc.returncode != 0:
        err = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        return InstallResult(False, f"{package} was installed into {target} but does not import: "
                             f"{err[-1] if err else 'no error message'}", log + err)
    version = proc.stdout.strip()
    return InstallResult(True, f"Installed {package} {version} into {target}".replace("  ", " "), log)


def message_for(line: str) -> str | None:
    """A progress line worth showing, from pip's output."""
    for pattern, text in ((r"^Processing (.+)", "Reading {0}"), (r"^Collecting (\S+)", "Collecting {0}"),
                          (r"^(?:Looking in|Obtaining)", "Looking for packages"),
                          (r"^Downloading (\S+)", "Downloading {0}"),
                          (r"^Installing collected packages: (.+)", "Installing {0}"),
                          (r"^Successfully installed (.+)", "Installed {0}")):
        m = re.match(pattern, line.strip())
        if m:
            return text.format(*(os.path.basename(g) for g in m.groups()))
    return None


def install(target: str, source: str, path: str = "", package: str = "torch", online_access: bool = True,
            progress=None) -> InstallResult:
    """Install synchronously (batch and headless use); `progress(text)` hears each step."""
    problem = check_source(source, path, online_access)
    if problem:
        return InstallResult(False, problem)
    inst = Installer(target, source, path, package)
    try:
        inst.start()
    except OSError as e:
        return InstallResult(False, f"pip could not be started with {sys.executable}: {e}")
    while not inst.done:
        for line in inst.poll():
            text = message_for(line)
            if text and progress:
                progress(text)
    for line in inst.poll():
        text = message_for(line)
        if text and progress:
            progress(text)
    return inst.finish()
