"""``granflow.open`` and ``granflow.open_sweep``: trajectories as lazy continuum fields.

:func:`open` gives one run as an xarray Dataset of per-snapshot fields (through the
``granflow`` xarray backend, :mod:`granflow.readers._backend`); :func:`open_sweep` stacks
the runs of a sweep (a folder written by ``granflow sweep``, whose manifest
:data:`SWEEP_MANIFEST` lists its seeds, or a list of run files) on an ``rpm`` dimension. Both
live here, so neither calls back into a higher layer.

The ``ds.granflow`` plotting accessor is registered by importing :mod:`granflow.plot`
(``granflow.open`` at the top level does it for you); this module does not.
"""

from __future__ import annotations

import json
import os
import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np
import xarray as xr

from granflow.errors import SweepError

from ._backend import DEFAULT_CACHE_BYTES, dataset_from_source, open_field_source
from ._universe_source import is_universe

__all__ = ["open", "open_sweep", "sweep_paths", "SWEEP_MANIFEST"]

#: the manifest ``granflow sweep`` writes into its output folder (parameters, seeds)
SWEEP_MANIFEST = "sweep.json"


def open(
    path: str | os.PathLike,
    *,
    bin_size: float = 2.5,
    bead_diameter: float | None = None,
    particle_density: float | None = None,
    frames=None,
    chunks=None,
    method: str = "full",
    min_count: int = 4,
    kinetic_stress: str = "mean",
    shear_rate: str = "in_plane",
    units: dict | None = None,
    particle_group: str | None = None,
    extent=None,
    wall_contacts: bool = True,
    cache_bytes: int = DEFAULT_CACHE_BYTES,
    **universe_options,
) -> xr.Dataset:
    """Open an H5MD trajectory as per-snapshot continuum fields on the (x, z) bin grid.

    Returns at once: only metadata is read. Each variable is computed on demand for the
    frames asked for (``ds.isel(time=slice(0, 10)).pressure.values`` reads and bins ten
    frames), and all variables of a frame share one binning (a per-file cache). The
    Dataset follows the contract of :doc:`/dataset` (dims ``time, x, z, i, j``; coords ``step``,
    ``frame``, ``inside``, ``bin_volume``; ``units`` and ``long_name`` on every variable;
    the ``moment_*`` sums kept, so :func:`granflow.fields.pool` pools exactly) and carries
    the scene's ``/parameters`` as attributes. This is
    ``xarray.open_dataset(path, engine="granflow", ...)``.

    Parameters
    ----------
    path : str, os.PathLike, a list of them, or an MDAnalysis Universe
        An H5MD trajectory: granflow's (docs/h5md.rst) or another writer's (MDAnalysis's
        H5MDWriter, ...), converted to SI from its ``unit`` attributes. A list or tuple of
        runs at different speeds of one drum opens as one Dataset with an ``rpm``
        dimension (:func:`granflow.open_sweep`). A ``Universe`` of any format MDAnalysis
        reads gives its fields too (``units=`` is then the LAMMPS style of its raw
        numbers; contacts from LAMMPS dumps with ``contacts=``): see
        :func:`granflow.readers._universe_source.universe_field_source`.
    bin_size : float
        Bin edge along x and z in bead diameters (default 2.5, the reference's); bins span
        the periodic length along y.
    bead_diameter : float, optional
        Bead diameter d [m]; default ``/parameters`` ``bead_diameter``. Required for files
        without it.
    particle_density : float, optional
        Particle material density [kg m-3]; default ``/parameters`` ``particle_density``.
        Required for files without it (and gives the masses when the file has none).
    frames : slice or sequence of int, optional
        File frames to expose (default all); ``time`` then has one entry per frame given.
    chunks : int, dict or "auto", optional
        Make the variables dask arrays with these chunks (e.g. ``{"time": 10}``; ``{}``
        gives one frame per chunk). None (default): lazy numpy-backed arrays.
    method : {"full", "componentwise"}
        Velocity-gradient regression (see :func:`granflow.fields.derive`).
    min_count : int
        Fewest particles in a bin for the regression fields (NaN below).
    kinetic_stress : {"mean", "regression"}
        Kinetic stress about the bin's mean velocity (default) or about its velocity
        regression (see :func:`granflow.fields.derive`).
    shear_rate : {"in_plane", "full"}
        Shear rate and inertial number from the (x, z) block of D (default) or the whole
        tensor (see :func:`granflow.fields.derive`).
    units : dict, optional
        Units for datasets whose ``unit`` attribute is missing or wrong, by element name.
    particle_group : str, optional
        The group under ``/particles`` to read.
    extent : ((xmin, xmax), (zmin, zmax)), optional
        Grid extent [m] for files without a drum (default: the beads' extent in frame 0).
    wall_contacts : bool
        Include bead-wall contacts in the contact stress (default True).
    cache_bytes : int
        Memory for cached per-frame fields (default 256 MiB).
    **universe_options
        For a Universe only: ``dt``, ``drum_radius``, ``drum_axis``, ``period``,
        ``contacts``, ``wall_dump``, ``contact_columns``, ``wall_columns``, ``preset``.

    Returns
    -------
    xarray.Dataset
        Fields of the contract (:doc:`/dataset`); ``attrs["notes"]`` says why a field is absent
        (no contacts, no radii, ...) and what was assumed.

    Raises
    ------
    TrajectoryError
        (a subclass) for unreadable, incomplete or inconsistent files.
    MissingParameterError
        When bead_diameter or particle_density is neither in the file nor given.

    Examples
    --------
    >>> ds = granflow.open("run.h5")                                   # doctest: +SKIP
    >>> ds.pressure.isel(time=-1).where(ds.inside).plot(x="x")        # doctest: +SKIP
    >>> ds = granflow.open("mda.h5md", bead_diameter=3e-3,             # doctest: +SKIP
    ...                    particle_density=2500.0, chunks={"time": 10})
    """
    if isinstance(path, (list, tuple)):
        if frames is not None:
            raise TypeError(
                "frames= selects snapshots of one run; for several runs use "
                "granflow.open_sweep(paths, first_frame=K) to skip a transient"
            )
        return open_sweep(
            path,
            bin_size=bin_size,
            chunks=chunks,
            bead_diameter=bead_diameter,
            particle_density=particle_density,
            method=method,
            min_count=min_count,
            kinetic_stress=kinetic_stress,
            shear_rate=shear_rate,
            units=units,
            particle_group=particle_group,
            extent=extent,
            wall_contacts=wall_contacts,
            cache_bytes=cache_bytes,
        )
    kwargs = dict(
        bin_size=bin_size,
        bead_diameter=bead_diameter,
        particle_density=particle_density,
        frames=frames,
        method=method,
        min_count=min_count,
        kinetic_stress=kinetic_stress,
        shear_rate=shear_rate,
        units=units,
        particle_group=particle_group,
        extent=extent,
        wall_contacts=wall_contacts,
        cache_bytes=cache_bytes,
    )
    if is_universe(path):  # an MDAnalysis Universe: an adapter stands in for the file
        from ._universe_source import universe_field_source

        fs = universe_field_source(path, **kwargs, **universe_options)
        time_chunk, other = _time_chunk(chunks, fs.path) if chunks is not None else (None, {})
        ds = dataset_from_source(
            fs, time_chunk=None if chunks is None else (time_chunk or max(1, len(fs.frames)))
        )
        return ds.chunk(other) if other else ds
    if universe_options:
        raise TypeError(
            f"granflow.open({os.fspath(path)!r}): {sorted(universe_options)} apply "
            "to an MDAnalysis Universe only"
        )
    if chunks is None:
        return xr.open_dataset(os.fspath(path), engine="granflow", **kwargs)
    # dask: one task per time chunk computes every variable of its frames (one binning),
    # each variable's chunk is a key of it -- so a frame is binned once whatever order
    # the scheduler runs the variables in, on any number of processes.
    time_chunk, other = _time_chunk(chunks, path)
    fs = open_field_source(path, **kwargs)
    ds = dataset_from_source(fs, time_chunk=time_chunk or max(1, len(fs.frames)))
    return ds.chunk(other) if other else ds


def _time_chunk(chunks, path):
    """(frames per chunk or 0 for all, chunks of other dims) from xarray-style ``chunks``."""
    if isinstance(chunks, dict):
        other = {k: v for k, v in chunks.items() if k != "time"}
        t = chunks.get("time", 1)
    elif chunks == "auto":
        other, t = {}, 1
    else:
        other, t = {}, chunks
    if t in (-1, None):
        return 0, other
    try:
        t = int(t)
    except (TypeError, ValueError):
        t = 0
    if t < 1:
        raise ValueError(
            f"{os.fspath(path)}: chunks={chunks!r}; expected a positive number of frames per "
            "chunk (int), a dict like {'time': 10}, 'auto' or -1 (all frames in one chunk)."
        )
    return t, other


def sweep_paths(source) -> list[pathlib.Path]:
    """The run files of a sweep: a folder's production runs, or the paths given.

    Parameters
    ----------
    source : folder, path or sequence of paths
        A folder written by ``granflow sweep`` (its ``*.h5`` production runs, sorted), a
        single run file, or several.

    Returns
    -------
    list of pathlib.Path

    Raises
    ------
    SweepError
        For a folder holding several seeds (open one seed's folder).
    FileNotFoundError
        For a folder without run files.
    """
    if isinstance(source, (str, os.PathLike)):
        p = pathlib.Path(source)
        if p.is_dir():
            m = p / SWEEP_MANIFEST
            if m.is_file():
                info = json.loads(m.read_text())
                if len(info.get("seeds", [0])) > 1:
                    raise SweepError(
                        f"{p} holds a sweep of seeds {info['seeds']}; open one seed's folder, "
                        f"e.g. open_sweep('{p / ('seed' + str(info['seeds'][0]))}')"
                    )
            paths = sorted(q for q in p.glob("*.h5"))
            if not paths:
                raise FileNotFoundError(
                    f"{p}: no run files (*.h5) in this folder; expected the production runs "
                    "of `granflow sweep -o FOLDER`"
                )
            return paths
        return [p]
    return [pathlib.Path(q) for q in source]


def open_sweep(
    source: str | os.PathLike | Sequence[str | os.PathLike],
    *,
    bin_size: float = 2.5,
    first_frame: int | None = None,
    chunks=None,
    **open_kwargs: Any,
) -> xr.Dataset:
    """Open the runs of a sweep as one Dataset with an ``rpm`` dimension.

    Parameters
    ----------
    source : folder or sequence of paths
        A folder written by :func:`granflow.sweep.sweep` (its production runs
        ``rpm*.h5``), or run files at different speeds of the same drum.
    bin_size : float
        Bin edge in bead diameters (see :func:`granflow.open`).
    first_frame : int, optional
        First snapshot of each run to keep (skip a transient).
    chunks : optional
        Passed to :func:`granflow.open` (dask-backed variables).
    **open_kwargs
        Other keyword arguments of :func:`granflow.open`.

    Returns
    -------
    xarray.Dataset
        The contract Dataset of each run stacked on ``rpm`` (sorted, units ``rpm``). Its
        ``time`` coordinate is the time since each run's first kept snapshot (s), the same
        for every speed; each run's own times are the coordinate ``run_time`` (on
        (rpm, time) when they differ between runs, on time alone when they agree). Runs of different lengths are padded with NaN (xarray outer join).

    Raises
    ------
    SweepError
        When runs share a speed, or their bin grids differ (different drums or bin sizes).

    Examples
    --------
    >>> ds = granflow.open_sweep("sweep/")                        # doctest: +SKIP
    >>> ds.pressure.sel(rpm=35)                                   # doctest: +SKIP
    """
    paths = sweep_paths(source)
    frames = slice(first_frame, None) if first_frame else None
    runs = []
    for p in paths:
        ds = open(p, bin_size=bin_size, frames=frames, chunks=chunks, **open_kwargs)
        if "drum_rpm" not in ds.attrs:
            raise SweepError(
                f"{p}: the run has no drum speed (/parameters drum_rpm); a sweep "
                "stacks drum runs at different speeds"
            )
        runs.append((float(ds.attrs["drum_rpm"]), p, ds))
    runs.sort(key=lambda r: r[0])
    speeds = [r[0] for r in runs]
    if len(set(speeds)) != len(speeds):
        dup = sorted({s for s in speeds if speeds.count(s) > 1})
        names = [str(p) for r, p, _ in runs if r in dup]
        raise SweepError(
            f"runs share the speed(s) {dup} rpm: {names}; open one run per speed "
            "(several seeds: one open_sweep per seed folder)"
        )
    ref_rpm, ref_path, ref = runs[0]
    stacked = []
    for _r, p, ds in runs:
        for dim in ("x", "z"):
            if ds.sizes[dim] != ref.sizes[dim] or not np.allclose(ds[dim].values, ref[dim].values):
                raise SweepError(
                    f"{p}: its bin grid along {dim} differs from {ref_path}'s "
                    f"({ds.sizes[dim]} vs {ref.sizes[dim]} bins); a sweep needs runs of the "
                    "same drum opened with the same bin_size"
                )
        t = ds["time"]
        rel = (t - t.isel(time=0)).values if ds.sizes["time"] else t.values
        ds = ds.assign_coords(run_time=("time", t.values, t.attrs))
        ds = ds.assign_coords(
            time=("time", rel, {"units": "s", "long_name": "time since the first kept snapshot"})
        )
        if "step" in ds.coords:
            ds = ds.assign_coords(step=("time", ds["step"].values, ds["step"].attrs))
        stacked.append(ds)
    out = xr.concat(
        stacked,
        dim=xr.DataArray(speeds, dims="rpm", name="rpm"),
        coords="different",
        compat="equals",
        join="outer",
        combine_attrs="drop_conflicts",
        data_vars="all",
    )
    out["rpm"].attrs.update(units="rpm", long_name="drum speed")
    out.attrs["runs"] = [str(p) for _, p, _ in runs]
    return out
