"""The BVH reader agrees with Blender's own BVH importer on real CMU clips, every joint, every frame."""
from __future__ import annotations

import gzip

import numpy as np
import pytest

import blender_env
from model.data.bvh import read_bvh
from model.data.mocap import y_up_to_z_up

CLIPS = ("07/07_01.bvh.gz", "05/05_06.bvh.gz", "131/131_01.bvh.gz", "16/16_01.bvh.gz")


@pytest.fixture(scope="module")
def bpy():
    if not blender_env.bpy_installed():
        pytest.skip("the bpy module is not installed (make test installs bpy==5.0.1)")
    return blender_env.import_bpy()


def blender_heads(bpy, path, frames, tmp_path) -> tuple[list[str], np.ndarray]:
    """Bone names and world head positions [F, B, 3] on frames 1..F after Blender's BVH import."""
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    plain = tmp_path / path.name.removesuffix(".gz")
    plain.write_bytes(gzip.decompress(path.read_bytes()))
    result = bpy.ops.import_anim.bvh(filepath=str(plain), global_scale=1.0, axis_forward='-Z', axis_up='Y',
                                     rotate_mode='NATIVE', update_scene_fps=False, update_scene_duration=True)
    assert result == {'FINISHED'}
    scene, rig = bpy.context.scene, bpy.context.object
    names = [b.name for b in rig.pose.bones]
    world = np.array(rig.matrix_world)
    heads = []
    for frame in range(1, frames + 1):      # the importer keys BVH frame k on scene frame k + 1
        scene.frame_set(frame)
        local = np.zeros(len(names) * 3)
        rig.pose.bones.foreach_get("head", local)
        heads.append(local.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3])
    return names, np.array(heads)


@pytest.mark.slow
@pytest.mark.parametrize("clip", CLIPS)
def test_joint_positions_equal_blenders_importer_within_a_millimetre(bpy, cmu, clip, tmp_path):
    path = cmu / clip
    if not path.exists():
        pytest.skip(f"{path} is not in the shared CMU folder")
    motion = read_bvh(path)
    names, heads = blender_heads(bpy, path, motion.frames, tmp_path)
    ours = y_up_to_z_up(motion.positions[:, [motion.index(n) for n in names]])
    assert heads.shape == ours.shape
    # Daz clips are in centimetres, the others in CMU units (x 0.056444 m); compare in metres.
    metres = 0.01 if motion.joints[0] == "hip" and "abdomen" in motion.joints else 0.0254 / 0.45
    worst = np.abs(heads - ours).max() * metres
    print(f"{clip}: {len(names)} bones, {len(heads)} frames, worst difference {worst * 1000:.4f} mm")
    assert worst < 1e-3
