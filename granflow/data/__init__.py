"""Example runs: small drum simulations made once and cached, like :mod:`skimage.data`.

The gallery, the tutorials and the tests need trajectories that show steady flow, not
the start-up transient, yet a clean clone ships no binary. Each entry here is therefore a
*recipe* (scene, simulated time, frame interval) whose run is simulated on first use and
kept in :func:`cache_dir`; later calls return the cached file at once. The file name
holds a hash of the recipe, so a changed recipe is simulated anew and never mixed with an
old file; a killed simulation is resumed on the next call.

Entries
-------
:func:`drum_run` (``run("drum")``)
    A 75 mm drum, 12 mm (4 beads) long, of 915 glass beads of 3 mm at 35 rpm, 40 % fill:
    1.2 s simulated, a frame every 10 ms; the examples use it from 0.6 s (frame 60), and
    :func:`granflow.laws.steady_state` finds its settling series steady from 0.5 s.
:func:`sweep_runs`
    The same machinery as ``granflow sweep`` on a 48 mm drum of 246 beads at 20, 40 and
    60 rpm: each speed settles 0.5 s from the settled state of the slower one (the first
    from the grid), then records 0.5 s of flow, a frame every 2 ms.

The recipes are :data:`RUNS` and :data:`SWEEP`. The cost of every entry is given in
particle-steps (beads x time steps of 2 us) because the wall time depends on the machine:
the drum's 5.5e8 took 110 s and the sweep's 3.7e8 about 4 min on two loaded cores.

Cache
-----
``GRANFLOW_DATA`` names the folder (``GRANFLOW_EXAMPLE_CACHE``, its former name, is still
read); by default ``$XDG_CACHE_HOME/granflow`` or ``~/.cache/granflow``. The docs build
points it at ``docs/_build/cache``. Delete the folder to simulate everything again.

Examples
--------
>>> import granflow
>>> path = granflow.data.drum_run()            # doctest: +SKIP
>>> first = granflow.data.steady_frame(path)     # doctest: +SKIP
>>> ds = granflow.open(path).isel(time=slice(first, None))  # doctest: +SKIP
"""

from ._runs import (
    RUNS,
    SWEEP,
    cache_dir,
    drum_run,
    run,
    simulate_cached,
    steady_frame,
    sweep_runs,
)

__all__ = [
    "RUNS",
    "SWEEP",
    "cache_dir",
    "drum_run",
    "run",
    "simulate_cached",
    "steady_frame",
    "sweep_runs",
]
