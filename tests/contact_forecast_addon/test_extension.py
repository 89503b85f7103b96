"""The repository builds into a valid Blender extension that installs, enables, disables and re-enables."""
from __future__ import annotations

import re
import sys
import zipfile
from pathlib import Path
from types import SimpleNamespace

import pytest

from blender_env import (
    REPO_ROOT,
    RecordingLayout,
    bpy_installed,
    build_extension,
    manifest,
    run_in_blender,
    validate_extension,
)


def registered_classes(blender) -> dict[str, bool]:
    """Every class the add-on registers, by name: whether Blender has it registered now."""
    classes = blender.submodule("contact_forecast_addon.ui.classes").CLASSES
    return {cls.__name__: cls.is_registered for cls in classes}


def test_manifest_follows_the_platform_rules():
    data = manifest()
    assert data["id"] == "contact_forecast"
    assert data["type"] == "add-on"
    assert (data["blender_version_min"], data["blender_version_max"]) == ("4.2.0", "5.1.0")
    assert data["license"] == ["SPDX:GPL-3.0-or-later"]
    assert set(data["permissions"]) == {"files", "network"}          # network: only Install PyTorch
    for text in (data["tagline"], data["permissions"]["files"], data["permissions"]["network"]):
        assert 0 < len(text) <= 64 and text[-1].isalnum(), text
    license_text = (REPO_ROOT / "LICENSE").read_text()
    assert license_text.split()[:7] == ["GNU", "GENERAL", "PUBLIC", "LICENSE", "Version", "3,", "29"]


# What the installed add-on runs, and nothing else: the Blender side, the networks and their weights.
ALLOWED_IN_ZIP = (
    r"blender_manifest\.toml", r"__init__\.py", r"LICENSE", r"README\.md", r"CHANGELOG\.md",
    r"contact_forecast_addon/[a-z_]+\.py",
    r"contact_forecast_addon/(rig|read|solve|write|blender_data|environment|ui|cli)/[a-z_]+\.py",
    r"contact_forecast_addon/rig/presets/[a-z_]+\.json",
    r"model/(__init__|skeleton|contact|dct|layers|pointops|pvcnn|contact_net|motion_net|forecaster|checkpoint)\.py",
    r"model/(configs|torch_backend|extend|ground)\.py", r"model/engine/[a-z_]+\.py",
    r"model/weights/[a-z_]+\.safetensors", r"model/weights/MODEL_CARD\.md",
)


def test_built_zip_holds_only_what_the_addon_runs(extension_zip):
    names = set(zipfile.ZipFile(extension_zip).namelist())
    assert sorted(n for n in names if not any(re.fullmatch(p, n) for p in ALLOWED_IN_ZIP)) == []
    for required in ("blender_manifest.toml", "__init__.py", "LICENSE", "contact_forecast_addon/__init__.py",
                     "contact_forecast_addon/api.py", "contact_forecast_addon/rig/presets/smplx.json",
                     "model/forecaster.py", "model/ground.py", "model/engine/contact_net.py",
                     "model/weights/motion_lite.safetensors"):
        assert required in names
    assert not [n for n in names if n.startswith(("model/world/", "model/data/", "contact_forecast_addon/dev/"))]


def test_the_zip_allow_list_refuses_what_a_user_never_runs():
    stray = ("pyflakes-4.1.0-py2.py3-none-any.whl", "model/train.py", "model/world/scenes.py",
             "contact_forecast_addon/dev/demo_scene.py", "tests/fixtures/forecast_0.1.0.blend")
    assert not [n for n in stray if any(re.fullmatch(p, n) for p in ALLOWED_IN_ZIP)]


@pytest.mark.skipif(not bpy_installed(), reason="Blender's extension CLI ships in the bpy module")
def test_exclude_patterns_drop_top_level_folders_only(tmp_path):
    # A source tree with a decoy of everything the patterns must drop, and nested look-alikes they must keep.
    source = tmp_path / "source"
    kept = ["blender_manifest.toml", "__init__.py", "model/__init__.py", "model/forecaster.py",
            "contact_forecast_addon/tests/__init__.py", "contact_forecast_addon/data/__init__.py"]
    dropped = ["tests/test_x.py", "data/seq.npz", "runs/log.txt", "dist/old.zip", "build/x.o",
               ".venv/lib/site.py", ".ci/run", "Makefile", "pyproject.toml", "requirements-dev.txt",
               "model/__pycache__/skeleton.cpython-311.pyc", "contact_forecast.zip", "stray-1.0-py3-none-any.whl",
               "model/data/__init__.py", "model/world/scenes.py", "model/train.py", "docs/method.md",
               "contact_forecast_addon/dev/run.py", "tests/fixtures/shot.blend"]
    for name in kept + dropped:
        (source / name).parent.mkdir(parents=True, exist_ok=True)
        (source / name).write_text("")
    (source / "blender_manifest.toml").write_bytes((REPO_ROOT / "blender_manifest.toml").read_bytes())

    zip_path = build_extension(tmp_path / "out", source=source)

    assert sorted(zipfile.ZipFile(zip_path).namelist()) == sorted(kept)


def test_built_zip_validates(extension_zip):
    assert "Success" in validate_extension(extension_zip)


def test_installed_addon_is_enabled_with_its_classes_registered(blender):
    bpy = blender.bpy
    assert blender.module == "bl_ext.user_default.contact_forecast"
    assert blender.enabled
    assert registered_classes(blender) == {
        "ContactForecastPreferences": True, "ContactForecastSceneSettings": True,
        "CONTACT_FORECAST_OT_check_environment": True, "CONTACT_FORECAST_OT_forecast": True,
        "CONTACT_FORECAST_OT_clear": True, "CONTACT_FORECAST_OT_clear_orphaned": True,
        "CONTACT_FORECAST_OT_apply": True,
        "CONTACT_FORECAST_OT_export_joint_map": True, "CONTACT_FORECAST_OT_install_torch": True,
        "VIEW3D_PT_contact_forecast": True}
    assert bpy.types.VIEW3D_PT_contact_forecast.bl_category == "Forecast"
    prefs = bpy.context.preferences.addons[blender.module].preferences
    assert type(prefs).__name__ == "ContactForecastPreferences"
    # On the class: an AddonPreferences instance's bl_idname reads as garbage in bpy 5.0.1, for every add-on.
    assert type(prefs).bl_idname == blender.module


def test_addon_imports_the_model_bundled_in_the_extension(blender):
    status = blender.submodule("contact_forecast_addon.environment.torch_status")

    assert status.addon_version() == manifest()["version"]
    assert status.known_skeleton_names() == ("smplx22", "gtaim21")
    # The relative import reached the installed copy of the model, not the repository's.
    bundled = Path(sys.modules[f"{blender.module}.model.skeleton"].__file__)
    assert REPO_ROOT not in bundled.parents
    assert blender.bpy.ops.contact_forecast.check_environment() == {'FINISHED'}


def test_panel_and_preferences_draw_version_torch_status_and_the_forecast_controls(blender, blender_scene):
    bpy = blender.bpy
    version = manifest()["version"]
    status = blender.submodule("contact_forecast_addon.environment.torch_status")
    torch_line = status.torch_status()
    if status.torch_available():
        assert torch_line.startswith("PyTorch 2.") and torch_line.endswith(": available (numpy engine built in)")
    else:
        assert torch_line == "Forecast engine: numpy (built in); PyTorch not installed (optional, for a GPU)"
    panel = SimpleNamespace(layout=RecordingLayout())
    bpy.types.VIEW3D_PT_contact_forecast.draw(panel, bpy.context)
    assert {"prop armature", "prop joint_map", "contact_forecast.forecast", "contact_forecast.clear",
            "contact_forecast.apply"} <= set(panel.layout.lines)

    prefs = SimpleNamespace(layout=RecordingLayout(), install_source='LOCAL', install_status="", backend='AUTO')
    type(bpy.context.preferences.addons[blender.module].preferences).draw(prefs, bpy.context)
    assert prefs.layout.lines[:2] == [f"Contact Forecast {version}", torch_line]
    assert {"contact_forecast.install_torch", "prop backend", "prop device", "prop motion_weights"} <= \
        set(prefs.layout.lines)


def test_disable_unregisters_the_classes_and_enable_registers_them_again(blender):
    bpy = blender.bpy
    try:
        assert bpy.ops.preferences.addon_disable(module=blender.module) == {'FINISHED'}
        assert not blender.enabled
        assert not any(registered_classes(blender).values())
        assert not hasattr(bpy.types, "VIEW3D_PT_contact_forecast")
    finally:
        assert bpy.ops.preferences.addon_enable(module=blender.module) == {'FINISHED'}
    assert blender.enabled
    assert all(registered_classes(blender).values())
    assert bpy.ops.contact_forecast.check_environment() == {'FINISHED'}


def test_fresh_blender_installs_and_enables_the_extension(extension_zip):
    result = run_in_blender("""
import importlib
from pathlib import Path
status = importlib.import_module(addon_module + ".contact_forecast_addon.environment.torch_status")
result["module"] = addon_module
result["enabled"] = addon_module in bpy.context.preferences.addons
result["panel"] = bpy.types.VIEW3D_PT_contact_forecast.is_registered
result["skeletons"] = list(status.known_skeleton_names())
result["installed_under_user_folder"] = Path(bpy.utils.user_resource('EXTENSIONS')) in Path(status.__file__).parents
""", extension_zip)

    assert result == {"module": "bl_ext.user_default.contact_forecast", "enabled": True, "panel": True,
                      "skeletons": ["smplx22", "gtaim21"], "installed_under_user_folder": True}
