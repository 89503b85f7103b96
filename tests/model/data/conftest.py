"""Sequences the data tests share."""
from __future__ import annotations

import numpy as np
import pytest

from model.data.sequence_io import MotionSequence


def walking_sequence(frames=200, skeleton="smplx22", joints=22, root=0, points=None, labels=True, seed=0):
    """A body gliding along +x at 1 m/s over a 2 cm floor grid with a wall at x = 5 m."""
    rng = np.random.default_rng(seed)
    offsets = rng.normal(0, 0.3, (joints, 3))
    offsets[root] = 0
    path = np.stack([np.arange(frames) / 30.0, np.full(frames, 1.0), np.full(frames, 0.95)], -1)
    x = path[:, None] + offsets[None]
    if points is None:
        g = np.arange(-1, 7, 0.02)
        floor = np.stack(np.meshgrid(g, np.arange(-1.5, 3.5, 0.02)), -1).reshape(-1, 2)
        wall = np.stack(np.meshgrid(np.arange(-1.5, 3.5, 0.02), np.arange(0, 2.5, 0.02)), -1).reshape(-1, 2)
        points = np.concatenate([np.c_[floor, np.zeros(len(floor))], np.c_[np.full(len(wall), 5.0), wall]])
    contact = behaviour = names = None
    if labels:
        contact = -np.ones((frames, joints), int)
        contact[::2, 7] = rng.integers(0, len(points), frames // 2 + frames % 2)
        behaviour, names = np.arange(frames) % 6, ("idle", "walk", "stairs", "sit", "step_up", "touch")
    return MotionSequence(joints=x, scene_points=points, skeleton=skeleton, fps=30.0, scene_id="s",
                          name="walker", contact_joint_point=contact, behaviour=behaviour, behaviour_names=names)


@pytest.fixture(scope="session")
def walker():
    """`walking_sequence`, the function: call it with the frames, skeleton and labels a test needs."""
    return walking_sequence


@pytest.fixture(scope="session")
def cmu():
    """The CMU clips of ../shared/data/cmu (outside the repository; docs/motion_capture.md)."""
    from blender_env import REPO_ROOT

    folder = REPO_ROOT.parent / "shared" / "data" / "cmu"
    if not (folder / "INDEX.md").exists():
        pytest.skip(f"the CMU motion capture is not at {folder} (it lives outside the repository, "
                    f"in the shared data folder)")
    return folder
