"""Data: the synthetic world the model learns from, readers for GTA-IM and PROX, and the window
dataset both training stages read. numpy only, except `windows` (a torch Dataset).

    python -m model.data.synthetic --out DIR --sequences K --seed S     # generate a data set

World frame everywhere: Z up, metres, 30 fps.
"""
from .sequence_io import (GTAIM_TEST_ROOMS, GTAIM_TRAIN_ROOMS, PROX_TEST_SCENES, PROX_TRAIN_SCENES,
                          MotionSequence, load_gtaim, load_prox, load_sequence, load_synthetic,
                          save_sequence)
from .synthetic import SyntheticConfig, generate_dataset, generate_sequence
from .timeline import TAGS as BEHAVIOURS

__all__ = ["MotionSequence", "load_sequence", "save_sequence", "load_synthetic", "load_gtaim", "load_prox",
           "GTAIM_TRAIN_ROOMS", "GTAIM_TEST_ROOMS", "PROX_TRAIN_SCENES", "PROX_TEST_SCENES",
           "SyntheticConfig", "generate_sequence", "generate_dataset", "BEHAVIOURS", "WindowDataset"]


def __getattr__(name):
    # The dataset needs torch; import it only when asked for, so numpy-only users never load it.
    if name == "WindowDataset":
        from .windows import WindowDataset
        return WindowDataset
    raise AttributeError(name)
