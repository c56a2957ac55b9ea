"""Numba flags in one place (the stumpy/pynndescent habit).

Every kernel of the project is decorated with :func:`jit` or :func:`pjit` from here, so
that caching, fastmath and the parallel switch are set once.  ``DEM_NUMBA_CACHE=0``
turns the on-disk cache off (useful when editing kernels).
"""

from __future__ import annotations

import os

import numba

#: Threading layer: GNU OpenMP where numba has it.  Measured on the 2-core machines of
#: this project: a parallel launch costs ~2 us with 'omp', ~20 us with 'tbb' in a tight
#: loop and up to milliseconds once TBB's workers have gone to sleep between the Python
#: calls of a stepping loop, and ~170 us with 'workqueue'.  ``NUMBA_THREADING_LAYER``
#: set by the user wins.
if "NUMBA_THREADING_LAYER" not in os.environ:
    try:
        from numba.np.ufunc import omppool  # noqa: F401

        numba.config.THREADING_LAYER = "omp"
    except ImportError:  # pragma: no cover - platform without GNU OpenMP in numba
        pass

CACHE: bool = os.environ.get("DEM_NUMBA_CACHE", "1") != "0"
#: Fastmath is off: contact laws compare overlaps with zero and the tests demand
#: reproducible, IEEE-conforming arithmetic.  Only ``nnan``-free contraction is allowed.
FASTMATH = {"contract", "arcp"}


def jit(*args, **kwargs):
    """``numba.njit`` with the project's defaults (cache, no-python, fixed fastmath)."""
    kwargs.setdefault("cache", CACHE)
    kwargs.setdefault("fastmath", FASTMATH)
    kwargs.setdefault("error_model", "numpy")
    kwargs.setdefault("boundscheck", False)
    return numba.njit(*args, **kwargs)


def pjit(*args, **kwargs):
    """Parallel variant of :func:`jit`; loops over ``numba.prange`` run on threads."""
    kwargs["parallel"] = True
    return jit(*args, **kwargs)


def set_threads(n: int | None) -> int:
    """Set the number of numba threads for the kernels and return it.

    ``None`` keeps the current setting.  Results are deterministic for a fixed number of
    threads: work is split into a fixed number of contiguous chunks, one per thread,
    and per-thread buffers are summed in a fixed order.
    """
    if n is not None:
        if n < 1 or n > numba.config.NUMBA_NUM_THREADS:
            raise ValueError(
                f"threads must be between 1 and {numba.config.NUMBA_NUM_THREADS} "
                f"(NUMBA_NUM_THREADS), got {n}"
            )
        numba.set_num_threads(n)
    return numba.get_num_threads()
