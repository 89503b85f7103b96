"""Fixtures shared by the test suite.

bpy tests run in this process against one Blender (see blender_env.py): `extension_zip` builds the
extension once per session, `blender` installs and enables it, `blender_scene` gives each test an
empty scene with the add-on enabled.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest

import blender_env
import blender_scenes as bs

_USER_RESOURCES = pytest.StashKey[str]()


def pytest_configure(config):
    # Before any test module can import bpy: Blender must never read or write the real user folders.
    path = tempfile.mkdtemp(prefix="contact-forecast-blender-")
    config.stash[_USER_RESOURCES] = path
    blender_env.isolate_user_resources(Path(path))


def pytest_unconfigure(config):
    shutil.rmtree(config.stash.get(_USER_RESOURCES, ""), ignore_errors=True)


@pytest.fixture(scope="session")
def extension_zip(tmp_path_factory) -> Path:
    """The extension zip, built from the working tree by Blender's CLI and validated (once a session)."""
    if not blender_env.bpy_installed():
        pytest.skip("the bpy module is not installed (make test installs bpy==5.0.1)")
    zip_path = blender_env.build_extension(tmp_path_factory.mktemp("extension"))
    blender_env.validate_extension(zip_path)
    return zip_path


@pytest.fixture(scope="session")
def blender(extension_zip) -> blender_env.InstalledAddon:
    """bpy in this process, with the extension installed and enabled (once a session)."""
    bpy = blender_env.import_bpy()
    return blender_env.InstalledAddon(bpy, blender_env.install_extension(bpy, extension_zip))


@pytest.fixture
def blender_scene(blender):
    """A fresh empty scene; the add-on is enabled (again, if an earlier test disabled it)."""
    bpy = blender.bpy
    if not blender.enabled:
        bpy.ops.preferences.addon_enable(module=blender.module)
    # read_homefile keeps the preferences, so the add-on stays enabled (read_factory_settings would not).
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    return bpy.context.scene


@pytest.fixture(scope="module")
def weights(blender, tmp_path_factory):
    """Small random checkpoints (N = 256), chosen in the add-on's preferences, for a test module."""
    yield from bs.chosen_weights(blender, tmp_path_factory.mktemp("weights"), num_points=256)


@pytest.fixture
def walk(blender, blender_scene, weights):
    """A 30 fps scene: the test character walking on a floor, at frame 60, with random weights chosen."""
    return bs.walk_scene(blender.bpy)

