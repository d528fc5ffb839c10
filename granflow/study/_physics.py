"""``granflow study physics``: what each physics option of the drum costs and changes.

Issue 12 item 5, *model only what a scene requires*: at one cell of the accuracy atlas
(one tc, one dt, one D/d), :func:`physics` runs the drum with each model of
:data:`granflow.study.MODELS` (the reference scene, the no-tension normal law,
frictionless beads and wall, frictionless beads only, a frictionless wall) on the same
seeds, measures the atlas's outcomes (:data:`granflow.study.OUTCOMES`, the same
:func:`granflow.study.analyse_run`) and two of the rotation
(:data:`PHYSICS_OUTCOMES`):

* ``bed_rotation``: the bed's angular momentum about the drum axis over the value it
  would have in solid-body rotation with the drum,
  Σ (z v_x - x v_z) / (Ω Σ (x² + z²)) over the beads of the production frames (equal
  masses; the drum axis is y at x = z = 0 and v = Ω (z, 0, -x) on the wall, see
  :class:`granflow.dem.Drum`). 1 is a bed locked to the drum, 0 a bed that the drum does
  not turn; a flowing bed lies between (its avalanching layer moves against the drum);
* ``mean_spin``: the mean bead angular speed |ω| (rad s-1) over beads and production
  frames; NaN with its reason where the run wrote no angular velocities (a scene without
  friction: the engine integrates no rotations).

The results are one Dataset with dims ``model`` and ``seed`` (the cell's tc, dt_ratio and
D/d are scalar coordinates), written to ``DIR/physics.nc`` after every run, and resumed
like the accuracy study (one run file per model and seed,
``DIR/D<r>/<model>-tc<tc>-dt<ratio>-seed<k>.h5``). :func:`physics_error` compares each
model with ``reference`` in units of the seed noise and gives the cost ratio.
"""

from __future__ import annotations

import math
import os
import pathlib
import time as _time
from collections.abc import Sequence

import numpy as np
import xarray as xr

from ._accuracy import (
    AccuracyRun,
    StudyError,
    _adopt,
    _execute,
    _load,
    _save,
    _tag,
    _variables,
    _write_manifest,
    plan_accuracy,
)
from ._models import MODELS
from ._outcomes import OUTCOMES

__all__ = [
    "PHYSICS_OUTCOMES",
    "PHYSICS_RESULTS",
    "PHYSICS_MANIFEST",
    "plan_physics",
    "physics",
    "physics_error",
    "bed_rotation",
]

#: the outcomes of the physics study beyond :data:`OUTCOMES`: name -> (units, long name)
PHYSICS_OUTCOMES: dict[str, tuple[str, str]] = {
    "bed_rotation": ("1", "bed angular momentum about the drum axis / solid-body value"),
    "mean_spin": ("rad s-1", "mean bead angular speed"),
}
#: the results store and the parameters, in the study folder
PHYSICS_RESULTS = "physics.nc"
PHYSICS_MANIFEST = "physics.json"


def plan_physics(
    out_dir,
    *,
    models: Sequence[str] = tuple(MODELS),
    tc: float = 2e-4,
    dt_ratio: float = 20.0,
    seeds: Sequence[int] = (0, 1, 2),
    diameter_ratio: float = 25.0,
    **kwargs,
) -> list[AccuracyRun]:
    """The runs of a physics study (no simulation); see :func:`physics`."""
    models = list(models)
    bad = [m for m in models if m not in MODELS]
    if bad:
        raise StudyError(f"models: {bad} are not among {list(MODELS)}")
    if len(set(models)) != len(models):
        raise StudyError(f"models: values repeat ({models}); give each once")
    if "reference" not in models:
        raise StudyError(
            f"models: got {models}; 'reference' is needed, every model is compared with it"
        )
    order = [m for m in MODELS if m in models]
    base = plan_accuracy(
        out_dir,
        tc=[tc],
        dt_ratio=[dt_ratio],
        seeds=seeds,
        diameter_ratio=[diameter_ratio],
        **kwargs,
    )
    import dataclasses

    runs = []
    for m in order:
        for r in base:
            p = pathlib.Path(r.path)
            name = f"{m}-tc{_tag(r.tc)}-dt{_tag(r.dt_ratio)}-seed{r.seed}.h5"
            runs.append(dataclasses.replace(r, model=m, path=str(p.with_name(name))))
    return runs


# ---------------------------------------------------------------------------------------
# the rotation outcomes, and the task


def bed_rotation(path: str | os.PathLike, settle: float, rpm: float) -> dict[str, float]:
    """``bed_rotation`` and ``mean_spin`` of one run file (see the module docstring).

    Parameters
    ----------
    path : path
        A drum run of :func:`granflow.simulate` (drum axis y through x = z = 0).
    settle : float
        Time (s) from which frames count.
    rpm : float
        Drum speed (rev min-1), the Ω of the solid-body value.

    Returns
    -------
    dict
        ``bed_rotation`` (1) and, if the file has angular velocities, ``mean_spin``
        (rad s-1).

    Raises
    ------
    ValueError
        No frame at or after ``settle``, or rpm = 0.
    """
    from granflow.h5md import H5MDSource

    omega = rpm * 2.0 * math.pi / 60.0
    if omega == 0:
        raise ValueError("rpm = 0: the solid-body angular momentum is zero")
    with H5MDSource(path) as src:
        times = np.asarray(src.time, float)
        first = int(np.searchsorted(times, settle - 1e-9))
        if first >= len(times):
            raise ValueError(f"no frame at or after settle = {settle} s")
        spin = "angular_velocity" in src.elements
        lz, solid, wsum, count = 0.0, 0.0, 0.0, 0
        for f in range(first, len(times)):
            x = src.read("position", f)
            v = src.read("velocity", f)
            lz += float(np.sum(x[:, 2] * v[:, 0] - x[:, 0] * v[:, 2]))
            solid += omega * float(np.sum(x[:, 0] ** 2 + x[:, 2] ** 2))
            if spin:
                w = src.read("angular_velocity", f)
                wsum += float(np.linalg.norm(w, axis=1).sum())
                count += w.shape[0]
    out = {"bed_rotation": lz / solid}
    if spin:
        out["mean_spin"] = wsum / count
    return out


def _physics_task(run: AccuracyRun, threads: int | None) -> dict:
    """:func:`granflow.study._accuracy._run_task` and the rotation outcomes."""
    from ._accuracy import _run_task

    result = _run_task(run, threads)
    failed = result["reasons"].get("repose_ellipse", "")
    if failed.startswith("simulation failed"):
        result["reasons"].update({n: failed for n in PHYSICS_OUTCOMES})
        return result
    try:
        result["values"].update(bed_rotation(run.path, run.settle, run.rpm))
    except Exception as exc:  # noqa: BLE001 - NaN with its reason, like every outcome
        why = f"{type(exc).__name__}: {exc}"
        result["reasons"].update({n: why for n in PHYSICS_OUTCOMES})
    if "mean_spin" not in result["values"] and "mean_spin" not in result["reasons"]:
        result["reasons"]["mean_spin"] = (
            "no angular_velocity in the run file: the scene has no friction, the engine "
            "integrates no rotations"
        )
    return result


# ---------------------------------------------------------------------------------------
# the store


def _names() -> list[str]:
    return _variables() + list(PHYSICS_OUTCOMES)


def _units(name: str) -> tuple[str, str]:
    base = name.rsplit("_", 1)[0] if name.endswith(("_low", "_high")) else name
    units, long_name = {**OUTCOMES, **PHYSICS_OUTCOMES}[base]
    if base != name:
        which = "lower" if name.endswith("_low") else "upper"
        long_name = f"{long_name}, {which} bound of the 95 % interval"
    return units, long_name


def _empty(models: list[str], seeds: list[int], run: AccuracyRun, attrs: dict) -> xr.Dataset:
    coords = {
        "model": ("model", list(models), {"units": "1", "long_name": "physics option"}),
        "seed": ("seed", [int(s) for s in seeds], {"units": "1", "long_name": "seed"}),
        "tc": ((), run.tc, {"units": "s", "long_name": "contact duration"}),
        "dt_ratio": ((), run.dt_ratio, {"units": "1", "long_name": "tc / dt"}),
        "diameter_ratio": (
            (),
            run.diameter_ratio,
            {"units": "1", "long_name": "drum diameter / bead diameter D/d"},
        ),
    }
    dims = ("model", "seed")
    shape = (len(models), len(seeds))
    ds = xr.Dataset(coords=coords, attrs=attrs)
    ds["description"] = ("model", [MODELS[m] for m in models], {"units": "1"})
    for name in _names():
        units, long_name = _units(name)
        ds[name] = (dims, np.full(shape, np.nan), {"units": units, "long_name": long_name})
        if not name.endswith(("_low", "_high")):
            ds["reason_" + name] = (
                dims,
                np.full(shape, "", dtype=object),
                {"units": "1", "long_name": f"why {name} is NaN"},
            )
    ds["done"] = (dims, np.zeros(shape, bool), {"units": "1", "long_name": "outcomes measured"})
    return ds


def _store(ds: xr.Dataset, run: AccuracyRun, result: dict) -> None:
    where = dict(model=run.model, seed=run.seed)
    for name, value in result["values"].items():
        if name in ds:
            ds[name].loc[where] = value
    for name, why in result["reasons"].items():
        if "reason_" + name in ds:
            ds["reason_" + name].loc[where] = why
    ds["done"].loc[where] = True


def physics(
    out_dir: str | os.PathLike = "physics",
    *,
    models: Sequence[str] = tuple(MODELS),
    tc: float = 2e-4,
    dt_ratio: float = 20.0,
    seeds: Sequence[int] = (0, 1, 2),
    diameter_ratio: float = 25.0,
    rpm: float = 35.0,
    bead_diameter: float = 0.003,
    fill: float = 0.4,
    settle: float = 0.6,
    duration: float = 2.4,
    frame_interval: float = 0.02,
    bin_size: float | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    threads: int | None = None,
    progress: bool = True,
) -> xr.Dataset:
    """Run the drum with each physics option at one cell and return the outcomes.

    Parameters
    ----------
    out_dir : path
        Folder of the run files, ``physics.nc`` and ``physics.json``; a study there is
        resumed.
    models : sequence of str
        Keys of :data:`granflow.study.MODELS`; ``reference`` is required.
    tc : float
        Contact duration (s) of beads and drum wall (default 2e-4 s, the atlas's
        recommendation at D/d = 25, :doc:`/accuracy`).
    dt_ratio : float
        dt = tc / dt_ratio (default 20).
    seeds : sequence of int
        Seeds of the initial velocities; at least 2 (default 0, 1, 2).
    diameter_ratio : float
        D/d (default 25: the 75 mm drum of the committed atlas).
    rpm, bead_diameter, fill, settle, duration, frame_interval, bin_size :
        As in :func:`granflow.study.accuracy` (rev min-1, m, 1, s, s, s, bead diameters);
        the defaults are those of the committed D/d = 25 atlas.
    scheduler, workers, threads, progress :
        As in :func:`granflow.study.accuracy`.

    Returns
    -------
    xarray.Dataset
        Dims ``model``, ``seed``; the outcomes of :data:`OUTCOMES` and
        :data:`PHYSICS_OUTCOMES` (with ``<name>_low``, ``<name>_high`` for the fitted
        parameters), ``reason_<name>`` and ``done``; scalar coordinates ``tc``,
        ``dt_ratio``, ``diameter_ratio``; ``description`` of each model. Also written to
        ``out_dir/physics.nc``.

    Raises
    ------
    StudyError
        Bad parameters, or ``out_dir`` holds a study with other parameters.

    Examples
    --------
    >>> ds = physics("phys", seeds=[0, 1])                         # doctest: +SKIP
    >>> physics_error(ds)["error_noise"].sel(outcome="repose_ellipse")  # doctest: +SKIP
    """
    runs = plan_physics(
        out_dir,
        models=models,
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
    r0 = runs[0]
    manifest = {
        "format": "granflow.study.physics",
        "version": 1,
        **{
            k: getattr(r0, k)
            for k in (
                "tc",
                "dt_ratio",
                "diameter_ratio",
                "rpm",
                "bead_diameter",
                "fill",
                "settle",
                "duration",
                "frame_interval",
                "bin_size",
            )
        },
    }
    _write_manifest(out / PHYSICS_MANIFEST, manifest, "a physics study")
    attrs = {k: v for k, v in manifest.items() if k not in ("tc", "dt_ratio", "diameter_ratio")}
    attrs["reference"] = "model reference"
    models_here = [m for m in MODELS if m in {r.model for r in runs}]
    seeds_here = sorted({r.seed for r in runs})
    old = _load(out / PHYSICS_RESULTS)
    if old is None:
        store = _empty(models_here, seeds_here, r0, attrs)
    else:
        # grow to the union, so that nothing measured is dropped
        union_m = [m for m in MODELS if m in set(models_here) | set(old["model"].values.tolist())]
        union_s = sorted(set(seeds_here) | {int(s) for s in old["seed"].values})
        store = _adopt(
            _empty(union_m, union_s, r0, attrs), old, dims=("model", "seed"), skip=("description",)
        )
    todo = [r for r in runs if not bool(store["done"].sel(model=r.model, seed=r.seed))]
    t0 = _time.perf_counter()
    if progress:
        print(
            f"physics: {len(runs)} runs, {len(runs) - len(todo)} already in "
            f"{out / PHYSICS_RESULTS}",
            flush=True,
        )
    if todo:
        _execute(
            store,
            todo,
            out / PHYSICS_RESULTS,
            scheduler=scheduler,
            workers=workers,
            threads=threads,
            progress=progress,
            t0=t0,
            done=len(runs) - len(todo),
            n_all=len(runs),
            task=_physics_task,
            store=_store,
            extra_outcomes=tuple(PHYSICS_OUTCOMES),
        )
    _save(store, out / PHYSICS_RESULTS)
    return store.sel(model=models_here, seed=seeds_here)


# ---------------------------------------------------------------------------------------
# the comparison


def physics_error(ds: xr.Dataset, outcomes=None, *, threshold: float = 2.0) -> xr.Dataset:
    """Each model's change against ``reference``, in outcome units and in seed-noise units.

    For an outcome x on the seeds of model m and of the reference, the noise of the
    comparison is the two-sample pooled seed standard deviation,
    σ_m² = (Σ_k (x_mk - x̄_m)² + Σ_k (x_ref,k - x̄_ref)²) / (n_m - 1 + n_ref - 1),
    the change e_m = x̄_m - x̄_ref, and the change is *free* (cannot be told from seed
    noise) when |e_m| ≤ threshold · σ_m √(1/n_m + 1/n_ref). For the reference itself σ is
    its own seed spread. NaN seeds are left out.

    Parameters
    ----------
    ds : xarray.Dataset
        Results of :func:`physics` (dims ``model``, ``seed``).
    outcomes : sequence of str, optional
        Default: every outcome of :data:`OUTCOMES` and :data:`PHYSICS_OUTCOMES` in
        ``ds`` except the cost.
    threshold : float
        Standard errors within which a change is free (default 2).

    Returns
    -------
    xarray.Dataset
        On dims ``outcome``, ``model``: ``mean``, ``spread`` (the model's own seed
        standard deviation), ``error``, ``noise`` (σ_m), ``error_noise`` (e_m / σ_m, 1),
        ``free`` (bool), ``n`` (measured seeds); on ``model``: ``cost`` (mean CPU s per
        simulated s), ``cost_low``, ``cost_high`` (its smallest and largest seed) and
        ``speedup`` (the reference's mean cost over the model's); ``units`` on
        ``outcome``.

    Examples
    --------
    >>> err = physics_error(ds)                                    # doctest: +SKIP
    >>> err["error_noise"].sel(outcome="repose_ellipse", model="no_tension")  # doctest: +SKIP
    """
    known = {**OUTCOMES, **PHYSICS_OUTCOMES}
    if outcomes is None:
        outcomes = [o for o in known if o in ds and o != "cpu_per_second"]
    if "reference" not in ds["model"].values.tolist():
        raise StudyError("physics_error: the Dataset has no 'reference' model to compare with")
    parts = {k: [] for k in ("mean", "spread", "error", "noise", "error_noise", "free", "n")}
    for name in outcomes:
        x = ds[name]
        n = x.notnull().sum("seed")
        mean = x.mean("seed", skipna=True)
        dev2 = ((x - mean) ** 2).sum("seed", skipna=True)
        dof = (n - 1).clip(min=0)
        ref = dict(model="reference")
        pooled_dof = dof + dof.sel(ref)
        pooled = (dev2 + dev2.sel(ref)).where(x["model"] != "reference", dev2)
        pooled_dof = pooled_dof.where(x["model"] != "reference", dof)
        sigma = np.sqrt(pooled / pooled_dof.where(pooled_dof > 0))
        err = mean - mean.sel(ref)
        se = sigma * np.sqrt(1.0 / n.where(n > 0) + 1.0 / n.sel(ref).where(n.sel(ref) > 0))
        parts["mean"].append(mean)
        parts["spread"].append(np.sqrt(dev2 / dof.where(dof > 0)))
        parts["error"].append(err)
        parts["noise"].append(sigma)
        parts["error_noise"].append(err / sigma)
        parts["free"].append(np.abs(err) <= threshold * se)
        parts["n"].append(n)
    dim = xr.DataArray(list(outcomes), dims="outcome", name="outcome")
    out = xr.Dataset({k: xr.concat(v, dim) for k, v in parts.items()})
    out["units"] = ("outcome", [known[o][0] for o in outcomes])
    cost = ds["cpu_per_second"]
    out["cost"] = cost.mean("seed")
    out["cost_low"] = cost.min("seed")
    out["cost_high"] = cost.max("seed")
    out["speedup"] = out["cost"].sel(model="reference") / out["cost"]
    for k in ("cost", "cost_low", "cost_high"):
        out[k].attrs = {"units": "s s-1", "long_name": f"CPU seconds per simulated second ({k})"}
    out["speedup"].attrs = {"units": "1", "long_name": "reference cost / model cost"}
    out["error_noise"].attrs = {"units": "1", "long_name": "change / pooled seed noise"}
    out["free"].attrs = {
        "units": "1",
        "long_name": f"|change| within {threshold:g} standard errors of the difference",
    }
    out.attrs["threshold"] = threshold
    return out
