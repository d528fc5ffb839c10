"""Running a sweep: its chains as dask tasks, each run resumed or started as needed.

For each seed the settling runs form a chain (speed k starts from the last frame of the
settling run of speed k − 1), and off each settling run hangs the production run of that
speed. The settling tasks of a chain carry a higher priority than the production runs, so
the chain advances first and production runs of slow speeds fill the workers meanwhile;
independent chains (several seeds) run side by side.

Each task is idempotent: :func:`run_complete` keeps a finished file as it is, a partial one
with a checkpoint is continued with ``simulate(resume=True)`` (bit for bit an uninterrupted
run), and anything else is started again. Killing a sweep and running it again therefore
loses nothing.
"""

from __future__ import annotations

import logging
import os
import pathlib
import time as _time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

import xarray as xr

from ._manifest import write_manifest
from ._plan import REFERENCE_RPM, RunSpec, parse_rpm, plan, rpm_name

__all__ = ["SweepResult", "run_complete", "sweep"]


def run_complete(path: str | os.PathLike, duration: float) -> bool:
    """Whether the run file at ``path`` holds a finished run of ``duration`` seconds.

    :func:`granflow.simulate` writes a frame at step 0, every ``snapshot_every`` steps and
    at the last step ``round(duration / dt)``; a run is finished when its last complete
    frame (``len(position/step)`` frames, a partial trailing frame never counts) is at that
    step. A killed run stops short of it; a missing or unreadable file is not finished.

    Parameters
    ----------
    path : str or os.PathLike
        A run file written by :func:`granflow.simulate`.
    duration : float
        The simulated time (s) the run was asked for.

    Returns
    -------
    bool
        True when the last complete frame is at the last step of ``duration``.

    Examples
    --------
    >>> run_complete("no-such-run.h5", 1.0)
    False
    """
    from granflow.h5md import H5MDSource

    p = pathlib.Path(path)
    if not p.is_file():
        return False
    try:
        with H5MDSource(p) as src:
            step = src.step
            dt = float(src.parameters["dt"])
    except (OSError, KeyError, ValueError):
        return False
    if step.size == 0:
        return False
    return int(step[-1]) >= int(round(duration / dt))


def _simulate(scene, path: pathlib.Path, duration: float, spec: RunSpec, every: int) -> str:
    """Bring the run at ``path`` to ``duration``: keep, resume or start it; its path."""
    import granflow as gf

    path.parent.mkdir(parents=True, exist_ok=True)
    if run_complete(path, duration):
        return str(path)
    from granflow.h5md import has_checkpoint

    if path.exists() and has_checkpoint(path):
        gf.simulate(
            scene,
            path,
            duration=duration,
            dt=spec.dt,
            snapshot_every=every,
            resume=True,
            progress=False,
            threads=spec.threads,
        )
        return str(path)
    # no file, or one killed before its first complete checkpoint: it holds at most the
    # initial frame, which starting again rewrites exactly, so nothing is lost
    gf.simulate(
        scene,
        path,
        duration=duration,
        dt=spec.dt,
        snapshot_every=every,
        progress=False,
        threads=spec.threads,
        overwrite=True,
    )
    return str(path)


def _settle_task(spec: RunSpec, previous: str | None) -> str:
    """Settle speed ``spec.rpm`` from the previous speed's settled state (or the grid)."""
    import granflow as gf

    if previous is None:
        scene = gf.Scene.drum(rpm=spec.rpm, seed=spec.seed, **spec.scene)
    else:
        scene = gf.Scene.from_run(previous, frame=-1, rpm=spec.rpm)
    return _simulate(
        scene, pathlib.Path(spec.settle_path), spec.settle, spec, spec.settle_snapshot_every
    )


def _production_task(spec: RunSpec, settled: str) -> str:
    """The production run of ``spec.rpm`` from the last frame of its settling run."""
    import granflow as gf

    scene = gf.Scene.from_run(settled, frame=-1)
    return _simulate(scene, pathlib.Path(spec.run_path), spec.duration, spec, spec.snapshot_every)


@dataclass
class SweepResult:
    """What :func:`sweep` ran: the production run files per seed, in increasing speed."""

    out_dir: pathlib.Path
    rpm: list[float]
    seeds: list[int]
    runs: dict[int, list[pathlib.Path]]
    settle_runs: dict[int, list[pathlib.Path]]
    reused: list[pathlib.Path]
    seconds: float

    def open(self, seed: int | None = None, **kwargs) -> xr.Dataset:
        """The production runs of one seed as one Dataset (see :func:`open_sweep`)."""
        from granflow.readers import open_sweep

        seed = self.seeds[0] if seed is None else seed
        return open_sweep(self.runs[seed], **kwargs)


def sweep(
    rpm: Iterable[float] | str = REFERENCE_RPM,
    out_dir: str | os.PathLike = "sweep",
    *,
    scene: dict | None = None,
    seeds: Sequence[int] = (0,),
    settle: float = 1.0,
    duration: float = 2.0,
    snapshot_every: int = 10_000,
    settle_snapshot_every: int | None = None,
    dt: float | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    threads: int | None = None,
    progress: bool = True,
) -> SweepResult:
    """Run the test space: each speed settled from the next slower one, on dask.distributed.

    Parameters
    ----------
    rpm : iterable of float or str
        Drum speeds (rpm), or ``"7:63:7"`` (stop included). Default: the reference's nine.
    out_dir : path
        Folder of the run files and ``sweep.json``; an existing sweep there is resumed.
    scene : dict, optional
        Keyword arguments of :meth:`granflow.Scene.drum` other than ``rpm`` and ``seed``
        (``drum_diameter``, ``bead_diameter``, ``fill``, ...). Default: the scaled drum.
    seeds : sequence of int
        One independent chain per seed (initial random velocities); chains run in parallel.
    settle : float
        Simulated time (s) of each settling run, at the new speed, before recording.
    duration : float
        Simulated time (s) of each production run.
    snapshot_every : int
        Steps between snapshots of the production runs (the reference: 10 000).
    settle_snapshot_every : int, optional
        Steps between snapshots of the settling runs (default ``snapshot_every``).
    dt : float, optional
        Time step (s); default the engine's rule from the contact duration.
    scheduler : str, optional
        Address of an existing dask scheduler (``tcp://host:8786``); default a
        ``LocalCluster`` of ``workers`` processes started for the sweep. The workers
        of an existing cluster must see ``out_dir`` at the same path (a shared file
        system) and have granflow installed.
    workers : int, optional
        Worker processes of the LocalCluster (default: as many as the chains can use,
        at most the CPU count).
    threads : int, optional
        Numba threads per simulation (default: CPU count // workers).
    progress : bool
        Print a line as each run finishes.

    Returns
    -------
    SweepResult
        Production and settling run paths per seed, and which files were reused.

    Raises
    ------
    SweepError
        For bad speeds or durations, or when ``out_dir`` holds a sweep with other
        parameters.

    Examples
    --------
    >>> res = sweep("7:63:7", "sweep", settle=1.0, duration=2.0)   # doctest: +SKIP
    >>> ds = res.open()                                             # doctest: +SKIP
    """
    from distributed import Client, LocalCluster, as_completed

    t0 = _time.perf_counter()
    rpms = parse_rpm(rpm) if isinstance(rpm, str) else parse_rpm(list(rpm))
    chains = plan(
        rpms,
        out_dir,
        seeds=seeds,
        scene=scene,
        settle=settle,
        duration=duration,
        snapshot_every=snapshot_every,
        settle_snapshot_every=settle_snapshot_every,
        dt=dt,
        threads=threads,
    )
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_manifest(out, chains)

    reused = [
        pathlib.Path(s.run_path) for c in chains for s in c if run_complete(s.run_path, s.duration)
    ]
    reused += [
        pathlib.Path(s.settle_path)
        for c in chains
        for s in c
        if run_complete(s.settle_path, s.settle)
    ]

    ncpu = os.cpu_count() or 1
    cluster = None
    if scheduler is None:
        # a chain's settling runs are sequential, its production runs can overlap them
        n = workers or max(1, min(ncpu, 2 * len(chains)))
        spec_threads = threads or max(1, ncpu // n)
        chains = [[_with_threads(s, spec_threads) for s in c] for c in chains]
        # worker logs would interleave with the progress lines; failures still surface
        # through fut.result() with their tracebacks
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.CRITICAL,
        )
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futures = {}
        for chain in chains:
            previous = None
            for s in chain:
                tag = f"{rpm_name(s.rpm)}-seed{s.seed}"
                settled = client.submit(
                    _settle_task,
                    s,
                    previous,
                    key=f"settle-{tag}",
                    pure=False,
                    priority=100 - s.index,
                )
                run = client.submit(
                    _production_task, s, settled, key=f"run-{tag}", pure=False, priority=-s.index
                )
                futures[settled] = ("settled", s)
                futures[run] = ("run", s)
                previous = settled
        for fut in as_completed(list(futures)):
            kind, s = futures[fut]
            path = fut.result()  # re-raises a failed run here, with its traceback
            if progress:
                print(
                    f"[{_time.perf_counter() - t0:8.1f} s] {kind:>7s} {s.rpm:g} rpm "
                    f"(seed {s.seed}): {path}",
                    flush=True,
                )
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return SweepResult(
        out_dir=out,
        rpm=rpms,
        seeds=[c[0].seed for c in chains],
        runs={c[0].seed: [pathlib.Path(s.run_path) for s in c] for c in chains},
        settle_runs={c[0].seed: [pathlib.Path(s.settle_path) for s in c] for c in chains},
        reused=reused,
        seconds=_time.perf_counter() - t0,
    )


def _with_threads(spec: RunSpec, threads: int) -> RunSpec:
    return replace(spec, threads=spec.threads or threads)
