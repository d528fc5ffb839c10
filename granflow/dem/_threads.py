"""numba threading for the DEM: the layer, the OpenMP spin, the thread count of a run.

Nothing happens at import. :func:`configure` is called by the DEM's entry points that
start numba's thread pool (``Engine`` and the neighbour-list build, which ``Scene``
validation uses too), once per process, before the first parallel kernel:

- numba's OpenMP threading layer is preferred (1.7x faster than TBB at two threads
  here), unless ``NUMBA_THREADING_LAYER`` is set or numba's setting is not the default;
- unless ``OMP_WAIT_POLICY`` or ``GOMP_SPINCOUNT`` is set, ``GOMP_SPINCOUNT=3000``: an
  idle OpenMP worker spins briefly (a few hundred microseconds at most), then sleeps.
  Unbounded spinning (``OMP_WAIT_POLICY=ACTIVE``) steals the cores of an oversubscribed
  machine (two threads measured 0.56x one thread at load average 5 on 2 cores);
  ``PASSIVE`` (sleep at once) pays a wake-up in every parallel region, which cost 30 %
  at two threads on a quiet machine, and the bounded spin was no slower than ``PASSIVE``
  with two busy-looping processes on the same 2 cores (docs/benchmarks/dem.rst). libgomp
  reads the variable when it is loaded, so it is set just before numba's OpenMP pool
  module is imported.

If numba's threads were already started by other code (another package's parallel
kernels), the layer cannot change any more and is left as it is. The results of a run
never depend on any of this, nor on the number of threads (``Engine``'s fixed chunks).
"""

from __future__ import annotations

import os

#: Spin count of an idle OpenMP worker before it sleeps (see the module docstring).
GOMP_SPINCOUNT = "3000"
#: The preferred numba threading layer.
LAYER = "omp"

_done = False


def configure() -> None:
    """Set up numba's threading for the DEM kernels (once; see the module docstring)."""
    global _done
    if _done:
        return
    _done = True
    import numba
    from numba.np.ufunc import parallel

    if parallel._is_initialized:  # someone started the pool: too late to choose
        return
    if "OMP_WAIT_POLICY" not in os.environ:
        os.environ.setdefault("GOMP_SPINCOUNT", GOMP_SPINCOUNT)
    if "NUMBA_THREADING_LAYER" in os.environ or numba.config.THREADING_LAYER != "default":
        return
    try:
        from numba.np.ufunc import omppool  # noqa: F401  (loads libgomp, which reads the spin)
    except ImportError:
        return
    numba.config.THREADING_LAYER = LAYER


def check_threads(threads):
    """``threads`` as an int in 1..NUMBA_NUM_THREADS (None stays None: the run's default)."""
    if threads is None:
        return None
    import numba

    try:
        t = int(threads)
    except (TypeError, ValueError):
        raise ValueError(f"threads must be a whole number; got {threads!r}") from None
    top = numba.config.NUMBA_NUM_THREADS
    if not 1 <= t <= top:
        raise ValueError(f"threads must be in 1..{top} (NUMBA_NUM_THREADS); got {threads!r}")
    return t
