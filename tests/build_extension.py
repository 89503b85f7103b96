"""Build and validate the extension zip with Blender's own extension CLI, from the bpy wheel.

The one build both `make extension` and the tests use (plain Python: bpy is found, never imported).
Development only, so it lives under tests/, which the built zip excludes.

    python tests/build_extension.py [--output-dir dist]     # prints the zip's path
"""
from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tomllib
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


class ExtensionBuildError(RuntimeError):
    """Blender's extension CLI is missing or failed; the message carries its output."""


def manifest(source: Path = REPO_ROOT) -> dict:
    """The parsed blender_manifest.toml of an extension source folder."""
    with open(Path(source) / "blender_manifest.toml", "rb") as fh:
        return tomllib.load(fh)


def extension_cli() -> Path:
    """blender_ext.py, the extension CLI shipped inside the bpy wheel (found without importing bpy).

    Its folder is bpy/<major.minor>/scripts/addons_core/bl_pkg/cli/, with the version folder differing
    between wheels (4.2, 4.5, 5.0), hence the glob.
    """
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise ExtensionBuildError(f"the bpy module is not installed in {sys.executable}: "
                                  f"pip install bpy==5.0.1 (or run make venv)")
    for location in spec.submodule_search_locations:
        found = sorted(Path(location).glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
        if found:
            return found[-1]
    raise ExtensionBuildError(f"no bl_pkg/cli/blender_ext.py inside the bpy package at "
                              f"{list(spec.submodule_search_locations)}: reinstall the bpy wheel")


def run_extension_cli(*args: str) -> str:
    """Run Blender's extension CLI under this Python; returns its output."""
    proc = subprocess.run([sys.executable, str(extension_cli()), *args],
                          capture_output=True, text=True, timeout=120)
    output = proc.stdout + proc.stderr
    if proc.returncode != 0:
        raise ExtensionBuildError(f"blender_ext.py {' '.join(args)} failed (exit {proc.returncode}):\n{output}")
    return output


def build_extension(output_dir: Path, source: Path = REPO_ROOT) -> Path:
    """Build the extension zip of `source` into `output_dir` as <id>-<version>.zip; returns its path."""
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)  # the CLI fails when the output folder is missing
    data = manifest(source)
    zip_path = output_dir / f"{data['id']}-{data['version']}.zip"
    run_extension_cli("build", "--source-dir", str(source), "--output-filepath", str(zip_path))
    return zip_path


def validate_extension(path: Path) -> str:
    """Validate a source folder or a built zip (the manifest and the archive's layout)."""
    return run_extension_cli("validate", str(path))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Build the versioned extension zip that Blender's "
                                                 "Install from Disk takes, and validate it.")
    parser.add_argument("--output-dir", type=Path, default=REPO_ROOT / "dist")
    parser.add_argument("--source-dir", type=Path, default=REPO_ROOT)
    args = parser.parse_args(argv)
    try:
        zip_path = build_extension(args.output_dir, args.source_dir)
        validate_extension(zip_path)
    except ExtensionBuildError as e:
        print(f"build_extension: {e}", file=sys.stderr)
        return 1
    print(zip_path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
