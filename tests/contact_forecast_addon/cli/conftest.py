"""Input files for the batch command's tests, and the two runs over them several tests read
(built once a session: each run starts a Blender per file)."""
from __future__ import annotations

import pytest

import blender_scenes as bs
from batch_runs import run_batch, save_scene


@pytest.fixture(scope="session")
def shots(blender, extension_zip, tmp_path_factory):
    """Input files and the options every run shares (the built extension, small random weights, 1 thread)."""
    bpy = blender.bpy
    root = tmp_path_factory.mktemp("batch")
    contact, motion = bs.write_checkpoints(root, num_points=256)
    folder = root / "shots"
    folder.mkdir()
    files = {
        "walk": save_scene(bpy, folder / "walk.blend"),
        "mixamo": save_scene(bpy, folder / "mixamo.blend", rigs=(("Runner", bs.mixamo_names()),), frame=75,
                             speed=1.5),
    }
    files["corrupt"] = folder / "corrupt.blend"
    files["corrupt"].write_bytes(b"BLENDER-v405" + bytes(range(256)) * 8)      # a header, then garbage
    others = root / "others"
    others.mkdir()
    files["empty"] = save_scene(bpy, others / "empty.blend", rigs=())
    files["two_rigs"] = save_scene(bpy, others / "two_rigs.blend", rigs=(("Hero", None), ("Twin", None)))
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    common = ["--extension", extension_zip, "--contact-weights", contact, "--motion-weights", motion,
              "--threads", "1"]
    return root, files, common


@pytest.fixture(scope="session")
def serial_run(shots):
    """The three files of shots/ (one corrupt), one at a time."""
    root, files, common = shots
    return run_batch(root / "shots" / "*.blend", "--out", root / "serial", *common)


@pytest.fixture(scope="session")
def parallel_run(shots):
    """The same three files, two at a time."""
    root, files, common = shots
    return run_batch(root / "shots" / "*.blend", "--out", root / "parallel", "--jobs", "2", *common)
