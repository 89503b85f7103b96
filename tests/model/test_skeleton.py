import numpy as np
import pytest
import torch

from model.skeleton import (
    GTAIM21,
    SMPLX22,
    bone_lengths,
    from_model_pose,
    get_skeleton,
    to_model_pose,
    with_bone_lengths,
)


def test_smplx_has_22_joints_rooted_at_the_pelvis_with_the_design_parents():
    assert SMPLX22.num_joints == 22 and SMPLX22.joints[SMPLX22.root] == "pelvis"
    assert SMPLX22.parents == (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)


def test_gtaim_is_rooted_at_spine4_and_every_limb_reaches_the_root():
    assert GTAIM21.root == 14 and GTAIM21.joints[14] == "spine4"
    for j in range(21):
        seen, k = 0, j
        while GTAIM21.parents[k] >= 0:
            k, seen = GTAIM21.parents[k], seen + 1
            assert seen < 21
        assert k == 14


def test_left_right_pairs_match_by_name():
    pairs = {(SMPLX22.joints[a], SMPLX22.joints[b]) for a, b in SMPLX22.left_right_pairs}
    assert ("left_wrist", "right_wrist") in pairs and len(pairs) == 8
    assert len(GTAIM21.left_right_pairs) == 7


def test_model_pose_keeps_the_global_root_and_makes_others_root_relative():
    x = np.random.default_rng(0).normal(size=(4, 22, 3)).astype(np.float32)
    p = to_model_pose(x, 0).reshape(4, 22, 3)
    assert np.allclose(p[:, 0], x[:, 0])
    assert np.allclose(p[:, 5], x[:, 5] - x[:, 0])
    assert np.allclose(from_model_pose(to_model_pose(x, 0), 0), x, atol=1e-6)
    t = torch.from_numpy(x)
    assert torch.allclose(from_model_pose(to_model_pose(t, 0), 0), t, atol=1e-6)


def test_unknown_skeleton_and_wrong_shapes_are_clear_errors():
    with pytest.raises(ValueError, match="known: smplx22, gtaim21"):
        get_skeleton("mixamo")
    with pytest.raises(ValueError, match=r"needs \[\.\.\., 22, 3\]"):
        SMPLX22.check((30, 21, 3), "past joints")


@pytest.mark.parametrize("skeleton", [SMPLX22, GTAIM21], ids=lambda s: s.name)
def test_rebuilding_with_bone_lengths_keeps_every_direction_and_takes_the_lengths_given(skeleton):
    g = np.random.default_rng(1)
    joints = g.normal(size=(4, 7, skeleton.num_joints, 3))
    lengths = g.uniform(0.05, 0.5, size=(4, 1, skeleton.num_joints - 1))       # one set per sequence
    out = with_bone_lengths(joints, lengths, skeleton)
    p, c = np.array(skeleton.bones).T
    d_in, d_out = joints[..., c, :] - joints[..., p, :], out[..., c, :] - out[..., p, :]
    assert np.allclose(bone_lengths(out, skeleton), np.broadcast_to(lengths, (4, 7, len(p))))
    cos = (d_in * d_out).sum(-1) / np.linalg.norm(d_in, axis=-1) / np.linalg.norm(d_out, axis=-1)
    assert np.allclose(cos, 1.0)
    assert np.array_equal(out[..., skeleton.root, :], joints[..., skeleton.root, :])
    # Its own lengths give the skeleton back.
    assert np.allclose(with_bone_lengths(joints, bone_lengths(joints, skeleton), skeleton), joints)
