"""Install PyTorch: offline from local wheels into the add-on's own, Python-specific folder.

The wheels here are tiny ones built by the tests (a real torch wheel is hundreds of MB); the
installer treats them exactly as it treats torch: pip into the target folder, then a fresh-Python
import check.
"""
from __future__ import annotations

import importlib
import shutil
import sys
import zipfile
from pathlib import Path

import pytest


def make_wheel(folder: Path, name="cf_demo_pkg", version="0.1", requires=(), tag="py3-none-any") -> Path:
    dist = f"{name}-{version}.dist-info"
    meta = (f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n"
            + "".join(f"Requires-Dist: {r}\n" for r in requires))
    files = {f"{name}/__init__.py": f"__version__ = {version!r}\n", f"{dist}/METADATA": meta,
             f"{dist}/WHEEL": (f"Wheel-Version: 1.0\nGenerator: contact-forecast-tests\nRoot-Is-Purelib: true\n"
                               f"Tag: {tag}\n")}
    files[f"{dist}/RECORD"] = "".join(f"{p},,\n" for p in files) + f"{dist}/RECORD,,\n"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}-{version}-{tag}.whl"
    with zipfile.ZipFile(path, "w") as zf:
        for p, text in files.items():
            zf.writestr(p, text)
    return path


@pytest.fixture
def installer(blender):
    return blender.submodule("contact_forecast_addon.environment.torch_install")


def test_a_local_wheel_installs_into_a_python_version_specific_folder(installer, tmp_path):
    wheel = make_wheel(tmp_path / "wheels")
    target = installer.packages_dir(str(tmp_path / "user"))
    steps = []

    result = installer.install(target, "LOCAL", str(wheel), package="cf_demo_pkg", online_access=False,
                               progress=steps.append)

    assert result.ok, result.message
    assert result.message == f"Installed cf_demo_pkg 0.1 into {target}"
    assert Path(target).parts[-2:] == (f"python{sys.version_info.major}.{sys.version_info.minor}", "site-packages")
    assert (Path(target) / "cf_demo_pkg" / "__init__.py").exists()
    assert any(s.startswith("Reading cf_demo_pkg-0.1") for s in steps)
    assert "Installed cf-demo-pkg-0.1" in steps
    site = [p for p in sys.path if p.endswith("site-packages")]
    assert not any((Path(p) / "cf_demo_pkg").exists() for p in site if p != target)


def test_a_folder_of_wheels_installs_the_package_with_its_dependencies(installer, tmp_path):
    folder = tmp_path / "wheels"
    make_wheel(folder, "cf_demo_dep", "1.2")
    make_wheel(folder, "cf_demo_pkg", "0.3", requires=["cf_demo_dep>=1"])
    target = installer.packages_dir(str(tmp_path / "user"))

    result = installer.install(target, "LOCAL", str(folder), package="cf_demo_pkg", online_access=False)

    assert result.ok, result.message
    assert (Path(target) / "cf_demo_dep").is_dir() and (Path(target) / "cf_demo_pkg").is_dir()


@pytest.mark.parametrize("case, message", [
    ("missing dependency", "cf_demo_dep is needed but no wheel of it is in"),
    ("damaged wheel", "damaged or not a wheel"),
    ("other platform", "for another Python or platform"),
    ("no wheels", "holds no wheel"),
    ("not a wheel", "is not a wheel"),
    ("nothing chosen", "Choose a torch wheel"),
])
def test_failed_installs_say_why_in_plain_words(installer, tmp_path, case, message):
    folder = tmp_path / "wheels"
    folder.mkdir()
    path = str(folder)
    if case == "missing dependency":
        path = str(make_wheel(folder, requires=["cf_demo_dep"]))
    elif case == "damaged wheel":
        bad = folder / "cf_demo_pkg-0.1-py3-none-any.whl"
        bad.write_bytes(b"this is not a zip file")
        path = str(bad)
    elif case == "other platform":
        path = str(make_wheel(folder, tag="cp27-cp27m-win32"))
    elif case == "not a wheel":
        (folder / "torch.tar.gz").write_bytes(b"x")
        path = str(folder / "torch.tar.gz")
    elif case == "nothing chosen":
        path = ""
    target = installer.packages_dir(str(tmp_path / "user"))

    result = installer.install(target, "LOCAL", path, package="cf_demo_pkg", online_access=False)

    assert not result.ok
    assert message in result.message
    assert not (Path(target) / "cf_demo_pkg").exists()


def test_online_sources_are_refused_while_online_access_is_off(blender, installer, blender_scene):
    bpy = blender.bpy
    assert "Online access is off" in installer.check_source("CPU", "", online_access=False)
    assert installer.check_source("CPU", "", online_access=True) is None
    if not bpy.app.online_access:
        with pytest.raises(RuntimeError, match="Online access is off"):
            bpy.ops.contact_forecast.install_torch(source='DEFAULT')


def test_the_linux_choices_warn_about_the_cuda_build_and_offer_the_cpu_one(installer):
    linux = {v.id: v for v in installer.variants("linux")}
    assert list(linux) == ["LOCAL", "CPU", "DEFAULT"]
    assert "several GB" in linux["DEFAULT"].description and "CPU" in linux["CPU"].label
    assert "download.pytorch.org/whl/cpu" in " ".join(installer.pip_command("/t", "CPU"))
    assert not linux["LOCAL"].online
    assert {v.id for v in installer.variants("win32")} == {"LOCAL", "DEFAULT", "CUDA"}


def test_the_operator_installs_into_the_extension_user_folder_and_refuses_a_folder_without_wheels(blender, tmp_path):
    bpy = blender.bpy
    ops = blender.submodule("contact_forecast_addon.ui.operators")
    folder = Path(ops.packages_folder())
    user = Path(bpy.utils.extension_path_user(blender.module, path=""))
    assert folder.parent.parent == user and folder.parts[-1] == "site-packages"
    assert not str(folder).startswith(str(Path(shutil.__file__).parent))   # not Blender's own Python
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(RuntimeError, match="holds no wheel"):
        bpy.ops.contact_forecast.install_torch(source='LOCAL', path=str(empty))
    with pytest.raises(RuntimeError, match="no such file or folder"):
        bpy.ops.contact_forecast.install_torch(source='LOCAL', path=str(tmp_path / "nope.whl"))


def test_packages_installed_for_the_addon_are_importable_once_it_is_enabled(blender, installer, tmp_path):
    bpy = blender.bpy
    ops = blender.submodule("contact_forecast_addon.ui.operators")
    target = ops.packages_folder()
    result = installer.install(target, "LOCAL", str(make_wheel(tmp_path, "cf_demo_enabled", "2.0")),
                               package="cf_demo_enabled", online_access=False)
    assert result.ok, result.message
    try:
        bpy.ops.preferences.addon_disable(module=blender.module)
        assert target not in sys.path
        bpy.ops.preferences.addon_enable(module=blender.module)
        assert target in sys.path
        assert importlib.import_module("cf_demo_enabled").__version__ == "2.0"
    finally:
        sys.modules.pop("cf_demo_enabled", None)
        shutil.rmtree(target, ignore_errors=True)


def _local_torch_wheel() -> Path | None:
    """A real torch wheel on this machine: $CONTACT_FORECAST_TORCH_WHEEL, or one in pip's find-links."""
    import os

    given = os.environ.get("CONTACT_FORECAST_TORCH_WHEEL")
    if given:
        return Path(given)
    for folder in os.environ.get("PIP_FIND_LINKS", "").split():
        found = sorted(Path(folder).glob(f"torch-*-cp{sys.version_info.major}{sys.version_info.minor}-*.whl"))
        if found:
            return found[-1]
    return None


@pytest.mark.skipif(_local_torch_wheel() is None, reason="no torch wheel on this machine "
                    "(set CONTACT_FORECAST_TORCH_WHEEL to a torch .whl)")
def test_a_real_torch_wheel_without_its_dependencies_names_the_missing_one(installer, tmp_path):
    wheel = _local_torch_wheel()
    folder = tmp_path / "wheels"
    folder.mkdir()
    (folder / wheel.name).symlink_to(wheel)
    target = installer.packages_dir(str(tmp_path / "user"))

    result = installer.install(target, "LOCAL", str(folder / wheel.name), online_access=False)

    assert not result.ok
    assert "is needed but no wheel of it is in" in result.message and "pip download torch" in result.message
    assert not (Path(target) / "torch").exists()


@pytest.mark.slow
@pytest.mark.skipif(not __import__("os").environ.get("CONTACT_FORECAST_TORCH_WHEELHOUSE"),
                    reason="set CONTACT_FORECAST_TORCH_WHEELHOUSE to a folder with torch and its dependency "
                    "wheels (pip download torch --dest <folder>); the install takes ~20 s and ~0.9 GB")
def test_a_real_torch_installs_offline_from_a_wheelhouse(installer, tmp_path):
    import os

    target = installer.packages_dir(str(tmp_path / "user"))
    try:
        result = installer.install(target, "LOCAL", os.environ["CONTACT_FORECAST_TORCH_WHEELHOUSE"],
                                   online_access=False)
        assert result.ok, result.message
        assert result.message.startswith("Installed torch 2.") and (Path(target) / "torch").is_dir()
    finally:
        shutil.rmtree(tmp_path / "user", ignore_errors=True)
