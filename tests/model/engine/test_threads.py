"""numpy's BLAS threads are set at run time, without threadpoolctl."""
import pytest

from model.engine import threads


def test_the_blas_numpy_loaded_takes_the_thread_count():
    if not threads.blas_controls():
        pytest.skip("this numpy has no BLAS whose threads can be set (Accelerate or none)")
    before = threads.blas_threads()
    try:
        assert threads.set_blas_threads(1) and threads.blas_threads() == 1
        assert threads.set_blas_threads(2) and threads.blas_threads() == 2
    finally:
        threads.set_blas_threads(before or 1)


def test_the_numpy_wheels_blas_is_found_here():
    """The pip numpy this project pins (OpenBLAS inside the wheel) must be found: Blender's numpy is the same kind."""
    import numpy as np
    if "openblas" not in str(np.show_config(mode="dicts")).lower():
        pytest.skip("this numpy is not built on OpenBLAS")
    assert any("openblas" in path.lower() for path, _, _ in threads.blas_controls())
