"""The example runs of :mod:`granflow.data`: recipes, the cache folder, simulate-once."""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the sweep module pulls in dask.distributed: only when a sweep is run
    from granflow.sweep import SweepResult

#: Recipes of the single example runs: name -> ``scene`` (:meth:`granflow.Scene.drum`
#: keyword arguments), ``duration`` (s simulated), ``snapshot_every`` (steps between frames)
#: and ``settle`` (s: the start-up transient the examples leave out).
#:
#: ``"drum"``: 915 beads x 600 000 steps of 2 us = 5.5e8 particle-steps. 35 rpm turns
#: the 75 mm drum by 126 degrees in its 0.6 s of settling: the bed has avalanched and
#: flows steadily from then on (the gallery's first example shows
#: :func:`granflow.features.steady_state` on it).
RUNS: dict[str, dict] = {
    "drum": {
        "scene": {"rpm": 35, "drum_diameter": 0.075, "drum_length": 0.012, "fill": 0.4, "seed": 0},
        "duration": 1.2,
        "snapshot_every": 5000,
        "settle": 0.6,
    },
}

#: Recipe of :func:`sweep_runs`: the keyword arguments of :func:`granflow.sweep.sweep`.
#:
#: Each speed settles ``settle`` seconds at its own speed before it records ``duration``
#: seconds. 0.05 s of settling (the former gallery sweep) left the 20 rpm run in the fall
#: from the initial grid and the 40 and 60 rpm runs in nearly solid rotation: their
#: kinetic energy per unit mass in the drum's rotating frame was 0.09 and 0.06 of
#: (omega x 15 mm)^2 / 2, the rigid rotation's own scale at mid-bed. 0.5 s turns the drum
#: by 60 degrees at 20 rpm, past the bed's avalanche angle (its first avalanche starts at
#: 0.4 s); 40 and 60 rpm start from the flowing bed of the slower speed. Every production
#: run then flows all along (that ratio 1.2-2.0), in the intermittent avalanches of a drum
#: only 16 beads across: quarters of a run differ by up to 2x, its two halves by 3 %
#: (20 rpm), 23 % (40) and 11 % (60), and the 95th percentile of bead speed by 10, 7 and
#: 8 %. Cost: 246 beads x 3 speeds x 500 000 steps of 2 us = 3.7e8 particle-steps, on 2
#: worker processes.
SWEEP: dict = {
    "rpm": [20, 40, 60],
    "scene": {"drum_diameter": 0.048, "drum_length": 0.009, "fill": 0.35},
    "settle": 0.5,
    "duration": 0.5,
    "snapshot_every": 1000,
    "settle_snapshot_every": 5000,
}


def cache_dir() -> pathlib.Path:
    """The folder that holds the cached example runs (created on first use).

    Returns
    -------
    pathlib.Path
        ``$GRANFLOW_DATA`` when set, else ``$GRANFLOW_EXAMPLE_CACHE`` (its former name),
        else ``$XDG_CACHE_HOME/granflow``, else ``~/.cache/granflow``.

    Examples
    --------
    >>> import os, granflow
    >>> os.environ["GRANFLOW_DATA"] = "/tmp/granflow-data"
    >>> str(granflow.data.cache_dir())
    '/tmp/granflow-data'
    >>> del os.environ["GRANFLOW_DATA"]
    """
    for var in ("GRANFLOW_DATA", "GRANFLOW_EXAMPLE_CACHE"):
        if os.environ.get(var):
            return pathlib.Path(os.environ[var])
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (pathlib.Path(xdg) if xdg else pathlib.Path.home() / ".cache") / "granflow"


def _key(recipe: dict) -> str:
    return hashlib.sha1(json.dumps(recipe, sort_keys=True).encode()).hexdigest()[:10]


def simulate_cached(
    scene: dict,
    path: str | os.PathLike,
    duration: float,
    snapshot_every: int,
    *,
    threads: int | None = None,
    progress: bool = False,
) -> pathlib.Path:
    """Simulate a drum into ``path`` unless it is there: reuse a finished run, resume a partial one.

    Parameters
    ----------
    scene : dict
        :meth:`granflow.Scene.drum` keyword arguments.
    path : str or path-like
        The run file (its folder is created).
    duration : float
        Simulated time [s].
    snapshot_every : int
        Time steps between frames.
    threads : int, optional
        numba threads (default: numba's current setting).
    progress : bool
        Show the simulation's progress bar.

    Returns
    -------
    pathlib.Path
        ``path``, holding a finished run of ``duration`` seconds.

    Notes
    -----
    The caller owns the file name: a file of a finished run is returned as it is even if
    it was made from another scene, so put the parameters in the name (as :func:`run`
    does with a hash of the recipe).
    """
    import granflow as gf
    from granflow.sweep import run_complete

    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if run_complete(path, duration):
        return path
    if path.exists():
        try:
            gf.simulate(
                None, path, duration=duration, resume=True, progress=progress, threads=threads
            )
            return path
        except Exception:  # noqa: BLE001 - killed before its first checkpoint: start again
            pass
    gf.simulate(
        gf.Scene.drum(**scene),
        path,
        duration=duration,
        snapshot_every=snapshot_every,
        progress=progress,
        threads=threads,
        overwrite=True,
    )
    return path


def run(name: str = "drum", *, progress: bool = False) -> pathlib.Path:
    """The path of a cached example run, simulated on first use.

    Parameters
    ----------
    name : str
        A key of :data:`RUNS`: ``"drum"`` (see :func:`drum_run`).
    progress : bool
        Show the simulation's progress bar when it has to be simulated.

    Returns
    -------
    pathlib.Path
        ``cache_dir() / "<name>-<hash>.h5"``, the hash of the recipe, so that a changed
        recipe is simulated anew.

    Raises
    ------
    KeyError
        For a name that is not in :data:`RUNS`.

    Examples
    --------
    >>> import granflow
    >>> ds = granflow.open(granflow.data.run("drum"))   # doctest: +SKIP
    """
    if name not in RUNS:
        raise KeyError(f"unknown example run {name!r}; expected one of {sorted(RUNS)}")
    recipe = RUNS[name]
    path = cache_dir() / f"{name}-{_key(recipe)}.h5"
    return simulate_cached(
        recipe["scene"], path, recipe["duration"], recipe["snapshot_every"], progress=progress
    )


def drum_run(*, progress: bool = False) -> pathlib.Path:
    """The gallery's drum: 915 beads of 3 mm in a 75 mm drum at 35 rpm, 1.2 s.

    A frame every 10 ms (121 frames); the flow is steady from 0.6 s (frame 60,
    :func:`steady_frame`). The first call simulates it (5.5e8 particle-steps, minutes on
    two cores) into :func:`cache_dir`; later calls return the file at once.

    Parameters
    ----------
    progress : bool
        Show the simulation's progress bar when it has to be simulated.

    Returns
    -------
    pathlib.Path
        The H5MD run file.

    Examples
    --------
    >>> import granflow
    >>> path = granflow.data.drum_run()                      # doctest: +SKIP
    >>> granflow.open(path).sizes["time"]                    # doctest: +SKIP
    121
    """
    return run("drum", progress=progress)


def steady_frame(path: str | os.PathLike, settle: float | None = None) -> int:
    """Index of the first frame at or after ``settle`` seconds of a run.

    Parameters
    ----------
    path : str or path-like
        An H5MD run file.
    settle : float, optional
        Time [s]. Default: the ``settle`` of the :data:`RUNS` recipe the file was made
        from (a path returned by :func:`run`).

    Returns
    -------
    int
        The frame index; the last frame when the run ends before ``settle``.

    Raises
    ------
    ValueError
        ``settle`` omitted for a file that is not a current example run.

    Examples
    --------
    >>> import granflow
    >>> path = granflow.data.drum_run()          # doctest: +SKIP
    >>> granflow.data.steady_frame(path)         # doctest: +SKIP
    60
    """
    import numpy as np

    from granflow.readers import H5MDSource

    if settle is None:
        name, _, key = pathlib.Path(path).stem.rpartition("-")
        if name not in RUNS or key != _key(RUNS[name]):
            raise ValueError(
                f"steady_frame: {os.fspath(path)!r} is not an example run of "
                f"granflow.data.run(); pass settle= (s)"
            )
        settle = RUNS[name]["settle"]
    with H5MDSource(path) as src:
        t = np.asarray(src.time)
    # 1e-12 s: a frame time written as 0.6000000000000001 still counts as at 0.6 s
    return int(min(np.searchsorted(t, settle - 1e-12), max(t.size - 1, 0)))


def sweep_runs(*, workers: int = 2, progress: bool = False) -> SweepResult:
    """The gallery's sweep: three speeds of a small drum, each in steady flow.

    :func:`granflow.sweep.sweep` with :data:`SWEEP`: a 48 mm drum, 9 mm (3 beads) long,
    of 246 beads of 3 mm at 20, 40 and 60 rpm. Each speed settles 0.5 s (from the settled
    state of the next slower one, the first from the grid), then its production run
    records 0.5 s, a frame every 2 ms (251 frames), all of it flowing (intermittent
    avalanches, see :data:`SWEEP`). The first call simulates it (3.7e8 particle-steps,
    minutes on two cores) into ``cache_dir()/sweep-<hash>``.

    Parameters
    ----------
    workers : int
        Worker processes of the dask LocalCluster (one numba thread each).
    progress : bool
        Print a line as each run finishes.

    Returns
    -------
    granflow.sweep.SweepResult
        ``out_dir`` is the sweep folder (open it with :func:`granflow.open_sweep`);
        ``reused`` lists the run files found in the cache.

    Examples
    --------
    >>> import granflow
    >>> runs = granflow.open_sweep(granflow.data.sweep_runs().out_dir)   # doctest: +SKIP
    >>> runs.sizes["rpm"]                                                 # doctest: +SKIP
    3
    """
    from granflow.sweep import sweep

    recipe = dict(SWEEP)
    # the sweep folder resumes only the same sweep, so its name holds the recipe
    folder = cache_dir() / f"sweep-{_key(recipe)}"
    return sweep(recipe.pop("rpm"), folder, workers=workers, threads=1, progress=progress, **recipe)
