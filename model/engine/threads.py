"""numpy's BLAS threads, set at run time without threadpoolctl (Blender's Python does not ship it).

Environment variables (OPENBLAS_NUM_THREADS, ...) are read once, when numpy is first imported, and
inside Blender numpy is imported before any add-on runs; so the thread count is set by calling the BLAS
library numpy loaded, through ctypes, as threadpoolctl does: the library is found among the files the
process has mapped (Linux) or in numpy's own wheel folders (Windows, macOS), and its
`*_set_num_threads` entry point is called. A numpy without a known BLAS (Accelerate, or none) is left
as it is, and `set_blas_threads` says so by returning False.
"""
from __future__ import annotations

import ctypes
import functools
import os
from pathlib import Path

import numpy as np

# (library name part, the setter's and getter's symbol names), the 64-bit-integer builds first.
_KNOWN = (("openblas", ("scipy_openblas_set_num_threads64_", "openblas_set_num_threads64_",
                        "scipy_openblas_set_num_threads", "openblas_set_num_threads"),
           ("scipy_openblas_get_num_threads64_", "openblas_get_num_threads64_",
            "scipy_openblas_get_num_threads", "openblas_get_num_threads")),
          ("mkl_rt", ("MKL_Set_Num_Threads",), ("MKL_Get_Max_Threads",)),
          ("blis", ("bli_thread_set_num_threads",), ("bli_thread_get_num_threads",)))


def _library_paths() -> list[str]:
    """Shared libraries that may be numpy's BLAS: mapped ones (Linux), else those in numpy's folders."""
    found = []
    try:
        with open("/proc/self/maps") as fh:
            found = sorted({line.split()[-1] for line in fh if "/" in line and ".so" in line})
    except OSError:
        pass
    if not found:
        root = Path(np.__file__).parent
        for folder in (root.parent / "numpy.libs", root / ".libs", root / ".dylibs", root / "core"):
            if folder.is_dir():
                found += [str(p) for p in folder.iterdir() if p.suffix in (".so", ".dll", ".dylib")]
    return [p for p in found if any(name in os.path.basename(p).lower() for name, _, _ in _KNOWN)]


@functools.cache
def blas_controls() -> tuple:
    """((library path, setter, getter), ...) for each BLAS library found (cached: libraries stay loaded)."""
    controls = []
    for path in _library_paths():
        try:
            # RTLD_NOLOAD (POSIX): only a library that is loaded already, never a second copy
            lib = ctypes.CDLL(path, mode=getattr(os, "RTLD_NOLOAD", 0) | getattr(os, "RTLD_NOW", 0))
        except OSError:
            continue
        for name, setters, getters in _KNOWN:
            if name not in os.path.basename(path).lower():
                continue
            setter = next((getattr(lib, s) for s in setters if hasattr(lib, s)), None)
            getter = next((getattr(lib, g) for g in getters if hasattr(lib, g)), None)
            if setter is not None:
                controls.append((path, setter, getter))
    return tuple(controls)


def set_blas_threads(threads: int) -> bool:
    """Let numpy's BLAS use `threads` threads (process-wide); False when no BLAS could be told."""
    controls = blas_controls()
    for _, setter, _ in controls:
        setter(ctypes.c_int(int(threads)))
    return bool(controls)


def blas_threads() -> int | None:
    """The thread count of numpy's BLAS (None when it cannot be read)."""
    for _, _, getter in blas_controls():
        if getter is not None:
            getter.restype = ctypes.c_int
            return int(getter())
    return None
