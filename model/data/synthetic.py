"""`python -m model.data.synthetic --out DIR --sequences K --seed S`: the public command that writes a
synthetic data set. The generator lives in `model/world/synthetic.py`; this name is kept for the
command line and for scripts that import the generator from here.
"""
from ..world.synthetic import SyntheticConfig, generate_dataset, generate_motion, generate_sequence, main, split_of

__all__ = ["SyntheticConfig", "generate_dataset", "generate_motion", "generate_sequence", "main", "split_of"]

if __name__ == "__main__":
    raise SystemExit(main())
