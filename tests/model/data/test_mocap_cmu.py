"""load_mocap on real CMU clips (../shared/data/cmu): an AMC with its ASF, and BVH of two flavours."""
from __future__ import annotations

import numpy as np
import pytest

from model.data.mocap import STATURE_PER_CHAIN, load_mocap
from model.skeleton import SMPLX22

CLIPS = ("02/02_01.amc.gz", "07/07_01.bvh.gz", "05/05_06.bvh.gz")
# Bones that are one bone of the file skeleton; spine1..3 and neck->head span several, which bend.
RIGID = [(p, c) for p, c in SMPLX22.bones if SMPLX22.joints[c] not in ("spine1", "spine2", "spine3", "neck",
                                                                      "left_collar", "right_collar", "head")]


@pytest.fixture(scope="module", params=CLIPS)
def clip(request, cmu):
    path = cmu / request.param
    if not path.exists():
        pytest.skip(f"{path} is not in the shared CMU folder")
    return load_mocap(path)


def _lowest_foot(joints):
    return joints[:, [SMPLX22.index(j) for j in ("left_ankle", "right_ankle", "left_foot", "right_foot")], 2].min(1)


def test_a_clip_is_22_smplx_joints_at_30_fps(clip):
    assert clip.skeleton == "smplx22" and clip.fps == 30.0
    assert clip.joints.shape[1:] == (22, 3) and clip.joints.dtype == np.float32 and clip.frames > 60


def test_the_body_is_a_plausible_height(clip):
    j = clip.joints[0].astype(np.float64)
    chain = [SMPLX22.index(n) for n in ("left_ankle", "left_knee", "left_hip", "pelvis", "spine1", "spine2",
                                        "spine3", "neck", "head")]
    height = STATURE_PER_CHAIN * np.linalg.norm(np.diff(j[chain], axis=0), axis=-1).sum()
    assert 1.4 < height < 2.0
    assert 1.3 < np.median(clip.joints[:, SMPLX22.index("head"), 2]) < 1.8      # Z up, head high


def test_the_feet_rest_on_the_floor(clip):
    assert abs(np.percentile(_lowest_foot(clip.joints), 5)) < 0.02


def test_bone_lengths_are_constant_over_time(clip):
    for p, c in RIGID:
        length = np.linalg.norm(clip.joints[:, c].astype(np.float64) - clip.joints[:, p], axis=-1)
        assert length.max() - length.min() < 1e-3, SMPLX22.joints[c]


def test_the_scene_is_a_floor_patch_under_the_path(clip):
    pts = clip.scene_points
    assert 3000 < len(pts) < 5000 and np.all(pts[:, 2] == 0)
    path = clip.joints[:, 0, :2]
    assert np.all(path.min(0) > pts[:, :2].min(0)) and np.all(path.max(0) < pts[:, :2].max(0))
