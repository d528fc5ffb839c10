"""``granflow sweep``: the test space of the reference, nine drum speeds on dask.distributed.

The reference study ran the drum at 7, 14, …, 63 rpm, each speed starting from the settled
state of the next slower one (thesis §3.4). :func:`sweep` does the same as a graph of
dask tasks: for each seed a *chain* of settling runs (speed k starts from the last frame
of the settling run of speed k − 1), and off each settling run the production run of that
speed. Production runs of slow speeds therefore overlap with the settling of faster ones,
and independent chains (several seeds) run side by side. Tasks go to a
``distributed.LocalCluster`` by default, or to an existing cluster (``scheduler=``).

Files: ``DIR/settle/rpm035.h5`` (settling) and ``DIR/rpm035.h5`` (production) for one
seed; ``DIR/seed<k>/...`` for several. ``DIR/sweep.json`` records the parameters, so that
running the same command again **resumes**: a complete run file is kept as it is, a
partial one is continued with ``simulate(resume=True)`` (the result equals an
uninterrupted run), a missing one is started. Nothing finished is ever lost.

:func:`open_sweep` opens the production runs as one Dataset with an ``rpm`` dimension,
so every analysis of :mod:`granflow.fields` and :mod:`granflow.laws` applies across
speeds.
"""

from __future__ import annotations

import argparse
import inspect
import json
import logging
import math
import os
import pathlib
import time as _time
from dataclasses import asdict, dataclass, field
from typing import Any, Iterable, Sequence

import numpy as np
import xarray as xr

from granflow.errors import SweepError

__all__ = [
    "RunSpec",
    "SweepResult",
    "SweepError",
    "parse_rpm",
    "plan",
    "sweep",
    "open_sweep",
    "run_complete",
    "add_parser",
]

#: the reference's test space (rpm)
REFERENCE_RPM = (7, 14, 21, 28, 35, 42, 49, 56, 63)


def __getattr__(name: str):
    # the reading side of a sweep lives in granflow.readers (below this module in the
    # layers); imported on first use so that `granflow sweep --help` stays fast
    if name == "open_sweep":
        from granflow.readers import open_sweep

        return open_sweep
    if name == "MANIFEST":
        from granflow.readers import SWEEP_MANIFEST

        return SWEEP_MANIFEST
    raise AttributeError(f"module 'granflow.sweep' has no attribute {name!r}")


# ---------------------------------------------------------------------------------------
# planning


def parse_rpm(text: str | Sequence[float]) -> list[float]:
    """Speeds from ``"7:63:7"`` (start:stop:step, stop included), ``"7,35,63"`` or a list.

    Raises
    ------
    SweepError
        When the text is not a range or list of positive numbers.
    """
    if not isinstance(text, str):
        try:
            values = [float(v) for v in text]
        except (TypeError, ValueError):
            raise SweepError(f"rpm {text!r}: expected speeds in rpm (numbers)") from None
    else:
        t = text.strip()
        try:
            if ":" in t:
                parts = [float(p) for p in t.split(":")]
                if len(parts) != 3 or parts[2] <= 0:
                    raise ValueError
                start, stop, step = parts
                n = int(math.floor((stop - start) / step + 1e-9)) + 1
                values = [start + k * step for k in range(max(n, 0))]
            else:
                values = [float(p) for p in t.split(",") if p.strip()]
        except ValueError:
            raise SweepError(
                f"--rpm {text!r}: expected start:stop:step (e.g. 7:63:7, stop included) or a "
                "comma-separated list (e.g. 7,35,63) of positive speeds in rpm"
            ) from None
    if not values or any(not np.isfinite(v) or v <= 0 for v in values):
        raise SweepError(f"--rpm {text!r}: expected at least one positive speed in rpm, got {values}")
    if len(set(values)) != len(values):
        raise SweepError(f"--rpm {text!r}: speeds repeat ({values}); give each speed once")
    return sorted(values)


def _rpm_name(rpm: float) -> str:
    return f"rpm{rpm:03.0f}" if float(rpm).is_integer() else f"rpm{rpm:07.3f}".replace(".", "p")


@dataclass(frozen=True)
class RunSpec:
    """One speed of one chain: where its two runs go and how long they last."""

    rpm: float
    seed: int
    index: int
    settle_path: str
    run_path: str
    settle: float
    duration: float
    snapshot_every: int
    settle_snapshot_every: int
    dt: float | None
    threads: int | None
    scene: dict = field(default_factory=dict)


def plan(
    rpm: Iterable[float],
    out_dir: str | os.PathLike,
    *,
    seeds: Sequence[int] = (0,),
    scene: dict | None = None,
    settle: float = 1.0,
    duration: float = 2.0,
    snapshot_every: int = 10_000,
    settle_snapshot_every: int | None = None,
    dt: float | None = None,
    threads: int | None = None,
) -> list[list[RunSpec]]:
    """The chains of a sweep, one per seed, each in increasing speed (no simulation).

    See :func:`sweep` for the parameters.
    """
    rpms = parse_rpm(rpm if isinstance(rpm, str) else list(rpm))
    out = pathlib.Path(out_dir)
    if settle <= 0 or duration <= 0:
        raise SweepError(f"settle and duration must be positive (s); got settle={settle}, "
                         f"duration={duration}")
    if snapshot_every < 1:
        raise SweepError(f"snapshot_every must be a positive number of steps, got {snapshot_every}")
    scene = dict(scene or {})
    bad = {"rpm", "seed"} & set(scene)
    if bad:
        raise SweepError(f"scene parameters {sorted(bad)} are set by the sweep itself (rpm= and "
                         "seeds=); remove them from scene")
    chains = []
    for seed in seeds:
        base = out if len(seeds) == 1 else out / f"seed{seed}"
        chain = []
        for k, r in enumerate(rpms):
            name = _rpm_name(r) + ".h5"
            chain.append(RunSpec(
                rpm=r, seed=int(seed), index=k,
                settle_path=str(base / "settle" / name), run_path=str(base / name),
                settle=float(settle), duration=float(duration),
                snapshot_every=int(snapshot_every),
                settle_snapshot_every=int(settle_snapshot_every or snapshot_every),
                dt=dt, threads=threads, scene=scene))
        chains.append(chain)
    return chains


# ---------------------------------------------------------------------------------------
# one run, on a worker


def run_complete(path: str | os.PathLike, duration: float) -> bool:
    """Whether the run file at ``path`` holds a finished run of ``duration`` seconds.

    :func:`granflow.simulate` writes a frame at step 0, every ``snapshot_every`` steps and
    at the last step ``round(duration / dt)``; a run is finished when its last complete
    frame (``len(position/step)`` frames, a partial trailing frame never counts) is at that
    step. A killed run stops short of it; a missing or unreadable file is not finished.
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
    import granflow as gf

    path.parent.mkdir(parents=True, exist_ok=True)
    if run_complete(path, duration):
        return str(path)
    from granflow.h5md import has_checkpoint

    if path.exists() and has_checkpoint(path):
        gf.simulate(scene, path, duration=duration, dt=spec.dt, snapshot_every=every,
                    resume=True, progress=False, threads=spec.threads)
        return str(path)
    # no file, or one killed before its first complete checkpoint: it holds at most the
    # initial frame, which starting again rewrites exactly, so nothing is lost
    gf.simulate(scene, path, duration=duration, dt=spec.dt, snapshot_every=every,
                progress=False, threads=spec.threads, overwrite=True)
    return str(path)


def _settle_task(spec: RunSpec, previous: str | None) -> str:
    """Settle speed ``spec.rpm`` from the previous speed's settled state (or the grid)."""
    import granflow as gf

    if previous is None:
        scene = gf.Scene.drum(rpm=spec.rpm, seed=spec.seed, **spec.scene)
    else:
        scene = gf.Scene.from_run(previous, frame=-1, rpm=spec.rpm)
    return _simulate(scene, pathlib.Path(spec.settle_path), spec.settle, spec,
                     spec.settle_snapshot_every)


def _production_task(spec: RunSpec, settled: str) -> str:
    """The production run of ``spec.rpm`` from the last frame of its settling run."""
    import granflow as gf

    scene = gf.Scene.from_run(settled, frame=-1)
    return _simulate(scene, pathlib.Path(spec.run_path), spec.duration, spec, spec.snapshot_every)


# ---------------------------------------------------------------------------------------
# the sweep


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


def _manifest(chains, extra: dict) -> dict:
    first = chains[0][0]
    return {
        "format": "granflow.sweep",
        "version": 1,
        "rpm": [s.rpm for s in chains[0]],
        "seeds": [c[0].seed for c in chains],
        "scene": first.scene,
        "settle": first.settle,
        "duration": first.duration,
        "snapshot_every": first.snapshot_every,
        "settle_snapshot_every": first.settle_snapshot_every,
        "dt": first.dt,
        **extra,
    }


def _check_manifest(path: pathlib.Path, new: dict) -> None:
    if not path.is_file():
        return
    old = json.loads(path.read_text())
    keys = ("scene", "settle", "duration", "snapshot_every", "settle_snapshot_every", "dt")
    diff = [k for k in keys if old.get(k) != new.get(k)]
    if diff:
        detail = ", ".join(f"{k}: {old.get(k)!r} there, {new.get(k)!r} now" for k in diff)
        raise SweepError(
            f"{path.parent} holds a sweep with other parameters ({detail}); resume it with "
            "the same parameters, or write the new sweep to another folder (-o)"
        )
    # each speed starts from the next slower one: the chains must agree on their common
    # speeds, so a new list may only extend (or shorten) the old one at the fast end
    old_rpm, new_rpm = list(old.get("rpm", [])), list(new.get("rpm", []))
    n = min(len(old_rpm), len(new_rpm))
    if old_rpm[:n] != new_rpm[:n]:
        raise SweepError(
            f"{path.parent} holds a sweep of {old_rpm} rpm; {new_rpm} rpm would change the "
            "starting state of runs already there (each speed starts from the next slower "
            "one). Add speeds only above the fastest, or use another folder (-o)"
        )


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
    chains = plan(rpms, out_dir, seeds=seeds, scene=scene, settle=settle, duration=duration,
                  snapshot_every=snapshot_every, settle_snapshot_every=settle_snapshot_every,
                  dt=dt, threads=threads)
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from granflow.readers import SWEEP_MANIFEST

    manifest = _manifest(chains, {})
    _check_manifest(out / SWEEP_MANIFEST, manifest)
    (out / SWEEP_MANIFEST).write_text(json.dumps(manifest, indent=2))

    reused = [pathlib.Path(s.run_path) for c in chains for s in c
              if run_complete(s.run_path, s.duration)]
    reused += [pathlib.Path(s.settle_path) for c in chains for s in c
               if run_complete(s.settle_path, s.settle)]

    ncpu = os.cpu_count() or 1
    cluster = None
    if scheduler is None:
        # a chain's settling runs are sequential, its production runs can overlap them
        n = workers or max(1, min(ncpu, 2 * len(chains)))
        spec_threads = threads or max(1, ncpu // n)
        chains = [[_with_threads(s, spec_threads) for s in c] for c in chains]
        # worker logs would interleave with the progress lines; failures still surface
        # through fut.result() with their tracebacks
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.CRITICAL)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futures = {}
        for chain in chains:
            previous = None
            for s in chain:
                tag = f"{_rpm_name(s.rpm)}-seed{s.seed}"
                settled = client.submit(_settle_task, s, previous, key=f"settle-{tag}",
                                        pure=False, priority=100 - s.index)
                run = client.submit(_production_task, s, settled, key=f"run-{tag}",
                                    pure=False, priority=-s.index)
                futures[settled] = ("settled", s)
                futures[run] = ("run", s)
                previous = settled
        for fut in as_completed(list(futures)):
            kind, s = futures[fut]
            path = fut.result()  # re-raises a failed run here, with its traceback
            if progress:
                print(f"[{_time.perf_counter() - t0:8.1f} s] {kind:>7s} {s.rpm:g} rpm "
                      f"(seed {s.seed}): {path}", flush=True)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return SweepResult(
        out_dir=out, rpm=rpms, seeds=[c[0].seed for c in chains],
        runs={c[0].seed: [pathlib.Path(s.run_path) for s in c] for c in chains},
        settle_runs={c[0].seed: [pathlib.Path(s.settle_path) for s in c] for c in chains},
        reused=reused, seconds=_time.perf_counter() - t0,
    )


def _with_threads(spec: RunSpec, threads: int) -> RunSpec:
    d = asdict(spec)
    d["threads"] = spec.threads or threads
    return RunSpec(**d)


# ---------------------------------------------------------------------------------------
# command line


# Scene.drum parameters set by the sweep itself or not expressible as one flag
_NOT_FLAGS = {"rpm", "seed", "material", "drum_material", "gravity"}


def _scene_parameters() -> list[tuple[str, Any, str]]:
    """(name, default, annotation) of the scalar Scene.drum parameters."""
    try:
        from granflow.dem import Scene

        sig = inspect.signature(Scene.drum)
    except (ImportError, AttributeError):  # engine not in this build: the pinned set
        return [("drum_diameter", 0.15, "float"), ("drum_length", 0.024, "float"),
                ("bead_diameter", 0.003, "float"), ("fill", 0.4, "float")]
    out = []
    for name, par in sig.parameters.items():
        if name in _NOT_FLAGS or par.kind in (par.VAR_KEYWORD, par.VAR_POSITIONAL):
            continue
        d = par.default
        if d is inspect.Parameter.empty or not (d is None or isinstance(d, (bool, int, float))):
            continue
        out.append((name, d, str(par.annotation)))
    return out


def _flag_type(default, annotation: str):
    if isinstance(default, bool):
        return None
    if isinstance(default, int) or "int" in annotation and "float" not in annotation:
        return int
    return float


def _command(args: argparse.Namespace) -> int:
    scene = {}
    for name, default, ann in _scene_parameters():
        value = getattr(args, name, None)
        if value is not None and value != default:
            scene[name] = value
    try:
        seeds = [int(s) for s in str(args.seeds).split(",") if s.strip()]
        res = sweep(args.rpm, args.output, scene=scene, seeds=seeds, settle=args.settle,
                    duration=args.duration, snapshot_every=args.snapshot_every,
                    settle_snapshot_every=args.settle_snapshot_every, dt=args.dt,
                    scheduler=args.scheduler, workers=args.workers, threads=args.threads)
    except (SweepError, ValueError, FileNotFoundError) as exc:
        print(f"granflow sweep: error: {exc}")
        return 1
    print(f"{len(res.rpm)} speeds x {len(res.seeds)} seed(s) in {res.seconds:.1f} s "
          f"({len(res.reused)} run files reused)")
    for seed, paths in res.runs.items():
        for p in paths:
            print(p)
    return 0


def add_parser(subparsers) -> None:
    """Register ``granflow sweep --rpm 7:63:7 -o DIR [scene flags] ...``."""
    parser = subparsers.add_parser(
        "sweep", help="run the test space (several drum speeds) on dask.distributed",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("--rpm", default="7:63:7",
                        help="speeds: start:stop:step (stop included) or a list (default 7:63:7)")
    parser.add_argument("-o", "--output", default="sweep", help="output folder (default sweep/)")
    parser.add_argument("--settle", type=float, default=1.0,
                        help="simulated seconds of settling at each speed (default 1.0)")
    parser.add_argument("--duration", type=float, default=2.0,
                        help="simulated seconds recorded at each speed (default 2.0)")
    parser.add_argument("--snapshot-every", type=int, default=10_000,
                        help="steps between snapshots (default 10000)")
    parser.add_argument("--settle-snapshot-every", type=int, default=None,
                        help="steps between snapshots while settling (default --snapshot-every)")
    parser.add_argument("--dt", type=float, default=None, help="time step in s (default: engine rule)")
    parser.add_argument("--seeds", default="0", help="comma-separated seeds, one chain each (default 0)")
    parser.add_argument("--scheduler", default=None,
                        help="address of an existing dask scheduler (default: a LocalCluster)")
    parser.add_argument("--workers", type=int, default=None,
                        help="LocalCluster worker processes (default: CPU count)")
    parser.add_argument("--threads", type=int, default=None,
                        help="numba threads per simulation (default: CPUs // workers)")
    group = parser.add_argument_group("scene (granflow.Scene.drum parameters)")
    for name, default, ann in _scene_parameters():
        flag = "--" + name.replace("_", "-")
        if isinstance(default, bool):
            group.add_argument(flag, action="store_true", default=default,
                               help=f"Scene.drum {name} (default {default})")
        else:
            group.add_argument(flag, type=_flag_type(default, ann), default=default,
                               help=f"Scene.drum {name} (default {default})")
    parser.set_defaults(func=_command)
