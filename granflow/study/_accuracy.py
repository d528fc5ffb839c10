"""``granflow study accuracy``: what a faster run costs the science, measured on the drum.

A researcher trades accuracy for speed by the contact duration tc (stiffness ∝ 1/tc²;
the stable time step scales with tc), the time step dt = tc / ``dt_ratio``, the drum
size in bead diameters D/d and the averaging time. :func:`accuracy` runs the matrix

* tc ∈ {1, 2, 4, 8} × 10⁻⁴ s (beads and drum wall alike),
* dt_ratio ∈ {20, 50} (dt = tc / dt_ratio),
* seeds (at least 2: their spread is the noise floor),
* D/d ∈ {50} by default (the scaled drum, 150 mm, 3 mm beads), optionally {25, 50},

at one drum speed (35 rpm by default), measures the outcomes of
:mod:`granflow.study._outcomes` on each run and its cost (CPU seconds per simulated
second), and stores them as one Dataset (``accuracy.nc``) with dims ``tc``,
``dt_ratio``, ``seed``, ``diameter_ratio``. :func:`granflow.study.error_in_noise` then
compares each cell with the reference cell (stiffest tc, smallest dt).

Each run is one file, ``DIR/D<r>/tc<tc>-dt<ratio>-seed<k>.h5``: the drum starts from the
grid with random velocities, runs ``settle + duration`` seconds, and the outcomes are
measured on the last ``duration`` seconds. The drum length scales with D (0.16 D, the
scaled drum's 24 mm at 150 mm) so that a D/d = 25 drum has a quarter of the beads, and
the fields' bin edge scales with D/d (2.5 d at D/d = 50) so that every drum is resolved
by the same number of bins. Frames are written every ``frame_interval`` seconds whatever
dt, so every cell is averaged over the same frames.

Running again **resumes**: a cell whose outcomes are in ``accuracy.nc`` is not
recomputed, a complete run file is analysed without simulating, and a partial one is
continued from its last checkpoint (:func:`granflow.simulate` ``resume=True``), or
started again when the engine refuses that checkpoint (:class:`~granflow.errors.CheckpointError`:
the engine is deterministic, so the outcome is the same). The parameters are kept in ``accuracy.json``; another matrix in the same folder is refused.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import time as _time
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
import xarray as xr

from granflow.errors import GranflowError

from ._outcomes import INTERVALS, OUTCOMES

__all__ = [
    "StudyError",
    "AccuracyRun",
    "plan_accuracy",
    "accuracy",
    "RESULTS",
    "MANIFEST",
    "DEFAULT_TC",
    "DEFAULT_DT_RATIO",
]

#: the contact durations of the matrix (s)
DEFAULT_TC = (1e-4, 2e-4, 4e-4, 8e-4)
#: dt = tc / dt_ratio
DEFAULT_DT_RATIO = (20, 50)
#: the results store and the parameters, in the study folder
RESULTS = "accuracy.nc"
MANIFEST = "accuracy.json"


class StudyError(GranflowError, ValueError):
    """A study asked for with impossible or conflicting parameters."""


@dataclass(frozen=True)
class AccuracyRun:
    """One cell and seed of the matrix: its scene, its run file and how long it lasts."""

    tc: float
    dt_ratio: float
    seed: int
    diameter_ratio: float
    path: str
    rpm: float
    bead_diameter: float
    fill: float
    settle: float
    duration: float
    frame_interval: float
    bin_size: float
    #: the physics option of :data:`granflow.study.MODELS` (``granflow study physics``)
    model: str = "reference"

    @property
    def dt(self) -> float:
        """Time step (s)."""
        return self.tc / self.dt_ratio

    @property
    def total(self) -> float:
        """Simulated time of the run file (s): settling and production."""
        return self.settle + self.duration

    @property
    def key(self) -> tuple:
        return (self.tc, self.dt_ratio, self.seed, self.diameter_ratio)


def _tag(x: float) -> str:
    return f"{x:g}".replace("+", "").replace(".", "p")


def plan_accuracy(
    out_dir,
    *,
    tc: Sequence[float] = DEFAULT_TC,
    dt_ratio: Sequence[float] = DEFAULT_DT_RATIO,
    seeds: Sequence[int] = (0, 1),
    diameter_ratio: Sequence[float] = (50,),
    rpm: float = 35.0,
    bead_diameter: float = 0.003,
    fill: float = 0.4,
    settle: float = 1.0,
    duration: float = 2.0,
    frame_interval: float = 0.02,
    bin_size: float | None = None,
) -> list[AccuracyRun]:
    """The runs of an accuracy matrix (no simulation); see :func:`accuracy`."""
    tc, dt_ratio = sorted(float(t) for t in tc), sorted(float(r) for r in dt_ratio)
    seeds, dr = sorted(int(s) for s in seeds), sorted(float(r) for r in diameter_ratio)
    for name, vals in (("tc", tc), ("dt_ratio", dt_ratio), ("diameter_ratio", dr)):
        if not vals or any(not math.isfinite(v) or v <= 0 for v in vals):
            raise StudyError(f"{name}: expected positive numbers, got {vals}")
        if len(set(vals)) != len(vals):
            raise StudyError(f"{name}: values repeat ({vals}); give each once")
    if len(seeds) < 2:
        raise StudyError(
            f"seeds: got {seeds}; at least 2 are needed, their spread is the "
            "noise against which every error is measured"
        )
    if len(set(seeds)) != len(seeds):
        raise StudyError(f"seeds: values repeat ({seeds})")
    if settle < 0 or duration <= 0 or frame_interval <= 0 or frame_interval > duration:
        raise StudyError(
            f"expected settle >= 0 s, duration > 0 s and 0 < frame_interval <= "
            f"duration; got settle={settle}, duration={duration}, "
            f"frame_interval={frame_interval}"
        )
    out = pathlib.Path(out_dir)
    runs = []
    for r in dr:
        for t in tc:
            for q in dt_ratio:
                for s in seeds:
                    path = out / f"D{_tag(r)}" / f"tc{_tag(t)}-dt{_tag(q)}-seed{s}.h5"
                    runs.append(
                        AccuracyRun(
                            tc=t,
                            dt_ratio=q,
                            seed=s,
                            diameter_ratio=r,
                            path=str(path),
                            rpm=float(rpm),
                            bead_diameter=float(bead_diameter),
                            fill=float(fill),
                            settle=float(settle),
                            duration=float(duration),
                            frame_interval=float(frame_interval),
                            bin_size=float(bin_size) if bin_size else 2.5 * r / 50.0,
                        )
                    )
    return runs


# ---------------------------------------------------------------------------------------
# one run, on a worker


def _scene(run: AccuracyRun):
    import dataclasses

    import granflow as gf
    from granflow.dem import GLASS, STEEL

    from ._models import model_options

    D = run.diameter_ratio * run.bead_diameter
    options = model_options(
        run.model,
        dataclasses.replace(GLASS, contact_duration=run.tc),
        dataclasses.replace(STEEL, contact_duration=run.tc),
    )
    return gf.Scene.drum(
        rpm=run.rpm,
        drum_diameter=D,
        drum_length=0.16 * D,
        bead_diameter=run.bead_diameter,
        fill=run.fill,
        seed=run.seed,
        **options,
    )


def _cost_path(run: AccuracyRun) -> pathlib.Path:
    return pathlib.Path(run.path).with_suffix(".cost.json")


def _simulate_run(run: AccuracyRun, threads: int | None) -> tuple[float, float]:
    """Make the run file complete; (CPU s, simulated s) spent on it, summed over resumes."""
    import granflow as gf
    from granflow.errors import CheckpointError
    from granflow.h5md import H5MDSource, has_checkpoint
    from granflow.sweep import run_complete

    path = pathlib.Path(run.path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cost_file = _cost_path(run)
    cost = (
        json.loads(cost_file.read_text()) if cost_file.is_file() else {"cpu": 0.0, "simulated": 0.0}
    )
    if run_complete(path, run.total):
        return cost["cpu"], cost["simulated"]
    every = max(1, int(round(run.frame_interval / run.dt)))
    start = 0.0
    # CPU time, not wall time: the cost of the physics, whatever else shares the CPUs. With
    # one numba thread the engine runs in the calling thread, so the thread's clock is the
    # run's even when a worker runs several tasks at once; with more threads only the
    # process clock sees them all (then the worker must run one task at a time)
    clock = _time.thread_time if threads == 1 else _time.process_time
    t0 = clock()
    resumed = False
    if path.exists() and has_checkpoint(path):
        with H5MDSource(path) as src:
            start = float(src.time[-1])
        try:
            gf.simulate(
                None, path, duration=run.total, resume=True, progress=False, threads=threads
            )
            resumed = True
        except CheckpointError:
            # a checkpoint the engine refuses cannot be continued: start the run again (the
            # engine is deterministic, so the result is the uninterrupted run's)
            start, cost = 0.0, {"cpu": 0.0, "simulated": 0.0}
            t0 = clock()
    if not resumed:
        gf.simulate(
            _scene(run),
            path,
            duration=run.total,
            dt=run.dt,
            snapshot_every=every,
            progress=False,
            threads=threads,
            overwrite=True,
        )
    cost = {"cpu": cost["cpu"] + clock() - t0, "simulated": cost["simulated"] + run.total - start}
    cost_file.write_text(json.dumps(cost))
    return cost["cpu"], cost["simulated"]


def _run_task(run: AccuracyRun, threads: int | None) -> dict:
    """Simulate (or reuse) and measure one run: {"values": ..., "reasons": ...}."""
    import warnings

    from ._outcomes import analyse_run

    values, reasons = {}, {}
    try:
        with warnings.catch_warnings():
            # dt = tc/20 is the engine's warning threshold, and the study's point
            warnings.simplefilter("ignore")
            cpu, simulated = _simulate_run(run, threads)
        values["cpu_per_second"] = cpu / simulated if simulated > 0 else math.nan
        if not simulated > 0:
            reasons["cpu_per_second"] = "no simulated time recorded (run file made elsewhere)"
    except Exception as exc:  # noqa: BLE001 - a run that cannot be made is NaN, not a crash
        why = f"simulation failed: {type(exc).__name__}: {exc}"
        return {"values": {}, "reasons": {name: why for name in OUTCOMES}}
    v, r = analyse_run(run.path, run.settle, bin_size=run.bin_size)
    values.update(v)
    reasons.update(r)
    return {"values": values, "reasons": reasons}


# ---------------------------------------------------------------------------------------
# the results store


def _variables() -> list[str]:
    names = []
    for name in OUTCOMES:
        names.append(name)
        if name in INTERVALS:
            names += [name + "_low", name + "_high"]
    return names


_DIMS = ("tc", "dt_ratio", "seed", "diameter_ratio")


def _grid(runs: list[AccuracyRun]) -> dict[str, list]:
    return {d: sorted({getattr(r, d) for r in runs}) for d in _DIMS}


def _empty(grid: dict[str, list], attrs: dict) -> xr.Dataset:
    coords = {
        "tc": ("tc", grid["tc"], {"units": "s", "long_name": "contact duration"}),
        "dt_ratio": ("dt_ratio", grid["dt_ratio"], {"units": "1", "long_name": "tc / dt"}),
        "seed": ("seed", [int(s) for s in grid["seed"]], {"units": "1", "long_name": "seed"}),
        "diameter_ratio": (
            "diameter_ratio",
            grid["diameter_ratio"],
            {"units": "1", "long_name": "drum diameter / bead diameter D/d"},
        ),
    }
    dims = ("tc", "dt_ratio", "seed", "diameter_ratio")
    shape = tuple(len(coords[d][1]) for d in dims)
    ds = xr.Dataset(coords=coords, attrs=attrs)
    for name in _variables():
        base = name.rsplit("_", 1)[0] if name.endswith(("_low", "_high")) else name
        units, long_name = OUTCOMES[base]
        if base != name:
            long_name = f"{long_name}, {'lower' if name.endswith('_low') else 'upper'} bound of the 95 % interval"
        ds[name] = (dims, np.full(shape, np.nan), {"units": units, "long_name": long_name})
        if base == name:
            ds["reason_" + name] = (
                dims,
                np.full(shape, "", dtype=object),
                {"units": "1", "long_name": f"why {name} is NaN"},
            )
    ds["done"] = (dims, np.zeros(shape, bool), {"units": "1", "long_name": "outcomes measured"})
    return ds


def _load(path: pathlib.Path) -> xr.Dataset | None:
    if not path.is_file():
        return None
    with xr.open_dataset(path) as ds:
        ds = ds.load()
    ds["done"] = ds["done"].astype(bool)
    for v in ds.data_vars:
        if str(v).startswith("reason_"):
            ds[v] = ds[v].fillna("").astype(object)
    return ds


def _save(ds: xr.Dataset, path: pathlib.Path) -> None:
    tmp = path.with_suffix(".nc.tmp")
    out = ds.copy()
    out["done"] = out["done"].astype(np.int8)
    for v in out.data_vars:
        if str(v).startswith("reason_"):
            out[v] = out[v].astype(str)
    out.to_netcdf(tmp)
    os.replace(tmp, path)  # a kill mid-write never leaves a half store


def _store(ds: xr.Dataset, run: AccuracyRun, result: dict) -> None:
    where = dict(tc=run.tc, dt_ratio=run.dt_ratio, seed=run.seed, diameter_ratio=run.diameter_ratio)
    for name, value in result["values"].items():
        if name in ds:
            ds[name].loc[where] = value
    for name, why in result["reasons"].items():
        if "reason_" + name in ds:
            ds["reason_" + name].loc[where] = why
    ds["done"].loc[where] = True


# ---------------------------------------------------------------------------------------
# the study


def _manifest(runs: list[AccuracyRun]) -> dict:
    keep = ("rpm", "bead_diameter", "fill", "settle", "duration", "frame_interval")
    first = asdict(runs[0])
    return {
        "format": "granflow.study.accuracy",
        "version": 1,
        **{k: first[k] for k in keep},
        "bin_size": sorted({(r.diameter_ratio, r.bin_size) for r in runs}),
    }


def accuracy(
    out_dir: str | os.PathLike = "accuracy",
    *,
    tc: Sequence[float] = DEFAULT_TC,
    dt_ratio: Sequence[float] = DEFAULT_DT_RATIO,
    seeds: Sequence[int] = (0, 1),
    diameter_ratio: Sequence[float] = (50,),
    rpm: float = 35.0,
    bead_diameter: float = 0.003,
    fill: float = 0.4,
    settle: float = 1.0,
    duration: float = 2.0,
    frame_interval: float = 0.02,
    bin_size: float | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    threads: int | None = None,
    progress: bool = True,
) -> xr.Dataset:
    """Run the speed-accuracy matrix on the drum and return its outcomes.

    Parameters
    ----------
    out_dir : path
        Folder of the run files, ``accuracy.nc`` and ``accuracy.json``; a study there
        is resumed.
    tc : sequence of float
        Contact durations (s) of beads and drum wall.
    dt_ratio : sequence of float
        Time steps as tc / dt.
    seeds : sequence of int
        Seeds of the initial velocities; at least 2.
    diameter_ratio : sequence of float
        Drum diameters in bead diameters, D/d (50: the 150 mm scaled drum).
    rpm : float
        Drum speed (rev min-1).
    bead_diameter : float
        d (m).
    fill : float
        Fill fraction of the drum volume.
    settle : float
        Simulated time (s) before the production part, from the grid.
    duration : float
        Simulated time (s) the outcomes are averaged over.
    frame_interval : float
        Time between frames (s), the same for every dt.
    bin_size : float, optional
        Bin edge in bead diameters (default 2.5 × (D/d) / 50).
    scheduler : str, optional
        Address of an existing dask scheduler; default a ``LocalCluster``. Its workers
        must see ``out_dir`` at the same path.
    workers : int, optional
        LocalCluster worker processes (default: the CPU count, at most the run count).
    threads : int, optional
        numba threads per simulation (default 1: one run per core, and its CPU time is
        its thread's; with more, run one task per worker so that the process's CPU time
        is the run's).
    progress : bool
        Print a line as each run finishes.

    Returns
    -------
    xarray.Dataset
        The outcomes of :data:`granflow.study.OUTCOMES` (with ``<name>_low`` and
        ``<name>_high`` for the fitted parameters), a ``reason_<name>`` string for
        each (empty when measured), and ``done``; dims ``tc``, ``dt_ratio``, ``seed``,
        ``diameter_ratio``; attrs the parameters. Also written to ``out_dir/accuracy.nc``.

    Raises
    ------
    StudyError
        Bad parameters, or ``out_dir`` holds a study with other parameters.

    Examples
    --------
    >>> ds = accuracy("acc", diameter_ratio=[25], settle=0.4, duration=1.6)  # doctest: +SKIP
    >>> error_in_noise(ds)["error_noise"].sel(dt_ratio=20)                    # doctest: +SKIP
    """
    runs = plan_accuracy(
        out_dir,
        tc=tc,
        dt_ratio=dt_ratio,
        seeds=seeds,
        diameter_ratio=diameter_ratio,
        rpm=rpm,
        bead_diameter=bead_diameter,
        fill=fill,
        settle=settle,
        duration=duration,
        frame_interval=frame_interval,
        bin_size=bin_size,
    )
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    manifest = _manifest(runs)
    _write_manifest(out / MANIFEST, manifest, "an accuracy study", ignore=("bin_size",))

    attrs = {k: v for k, v in manifest.items() if k not in ("bin_size",)}
    attrs["format"] = "granflow.study.accuracy"
    attrs["reference"] = "stiffest tc, largest dt_ratio"
    grid = _grid(runs)
    old = _load(out / RESULTS)
    if old is None:
        store = _empty(grid, attrs)
    else:
        # the store may hold other cells (a smaller or another matrix before): it grows to
        # the union of both grids, so that nothing measured is ever dropped from it
        union = {d: sorted(set(grid[d]) | set(old[d].values.tolist())) for d in _DIMS}
        store = _adopt(_empty(union, attrs), old)
    todo = [
        r
        for r in runs
        if not bool(
            store["done"].sel(
                tc=r.tc, dt_ratio=r.dt_ratio, seed=r.seed, diameter_ratio=r.diameter_ratio
            )
        )
    ]
    t0 = _time.perf_counter()
    n_all = len(runs)
    if progress:
        print(f"accuracy: {n_all} runs, {n_all - len(todo)} already in {out / RESULTS}", flush=True)
    if todo:
        _execute(
            store,
            todo,
            out / RESULTS,
            scheduler=scheduler,
            workers=workers,
            threads=threads,
            progress=progress,
            t0=t0,
            done=n_all - len(todo),
            n_all=n_all,
        )
    _save(store, out / RESULTS)
    return store.sel(grid)


def _write_manifest(mpath: pathlib.Path, manifest: dict, kind: str, ignore=()) -> None:
    """Write a study's parameters, refusing a folder that holds ``kind`` with other ones
    (the keys in ``ignore`` may differ)."""
    if mpath.is_file():
        old = json.loads(mpath.read_text())
        diff = [k for k in manifest if k not in ignore and old.get(k) != manifest[k]]
        if diff:
            detail = ", ".join(f"{k}: {old.get(k)!r} there, {manifest[k]!r} now" for k in diff)
            raise StudyError(
                f"{mpath.parent} holds {kind} with other parameters ({detail}); "
                "resume it with the same ones or use another folder (-o)"
            )
    mpath.write_text(json.dumps(manifest, indent=2))


def _adopt(ds: xr.Dataset, old: xr.Dataset, dims=_DIMS, skip=()) -> xr.Dataset:
    """Copy the cells of ``old`` that lie on ``ds``'s grid (``dims``) into ``ds``, every
    data variable but those in ``skip``."""
    common = {d: np.intersect1d(ds[d].values, old[d].values) for d in dims}
    if any(v.size == 0 for v in common.values()):
        return ds
    part = old.sel(common)
    for name in ds.data_vars:
        if name in part and name not in skip:
            ds[name].loc[common] = part[name].values
    return ds


def _execute(
    ds,
    todo,
    results_path,
    *,
    scheduler,
    workers,
    threads,
    progress,
    t0,
    done,
    n_all,
    task=None,
    store=None,
    extra_outcomes=(),
) -> None:
    """Run ``todo`` on dask, storing each result in ``ds`` and saving after each.

    ``task(run, threads)`` makes and measures one run (default :func:`_run_task`),
    ``store(ds, run, result)`` writes it in the Dataset (default :func:`_store`);
    ``extra_outcomes`` are the outcomes beyond :data:`OUTCOMES` that a lost task leaves
    NaN with its reason (``granflow study physics``).
    """
    import logging

    from distributed import Client, LocalCluster, as_completed

    cluster = None
    threads = threads or 1
    if scheduler is None:
        n = workers or max(1, min(os.cpu_count() or 1, len(todo)))
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            silence_logs=logging.CRITICAL,
        )
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        # the costliest runs first, so that the last ones to finish are short
        order = sorted(todo, key=lambda r: -r.dt_ratio / r.tc * r.diameter_ratio**2)
        futures = {
            client.submit(
                task or _run_task,
                r,
                threads,
                pure=False,
                key=f"{'accuracy' if r.model == 'reference' else r.model}-"
                f"D{_tag(r.diameter_ratio)}-tc{_tag(r.tc)}-dt{_tag(r.dt_ratio)}-seed{r.seed}",
            ): r
            for r in order
        }
        for fut in as_completed(list(futures)):
            r = futures[fut]
            try:
                result = fut.result()
            except Exception as exc:  # noqa: BLE001 - a lost worker: NaN with the reason
                why = f"task failed: {type(exc).__name__}: {exc}"
                names = list(OUTCOMES) + list(extra_outcomes)
                result = {"values": {}, "reasons": {n: why for n in names}}
            (store or _store)(ds, r, result)
            _save(ds, results_path)  # after every run: a kill loses at most the runs in flight
            done += 1
            if progress:
                failed = sorted(result["reasons"])
                note = f"; NaN: {', '.join(failed)}" if failed else ""
                rep = result["values"].get("repose_ellipse", math.nan)
                cost = result["values"].get("cpu_per_second", math.nan)
                model = "" if r.model == "reference" else f"{r.model} "
                print(
                    f"[{_time.perf_counter() - t0:7.1f} s] {done}/{n_all} {model}D/d={r.diameter_ratio:g} "
                    f"tc={r.tc:g} s dt=tc/{r.dt_ratio:g} seed {r.seed}: repose "
                    f"{rep:.2f}°, {cost:.1f} CPU s per s{note}",
                    flush=True,
                )
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
