"""``granflow.open``: a trajectory as lazy continuum fields (an xarray Dataset)."""

from __future__ import annotations

import os

import xarray as xr

import granflow.plot  # noqa: F401  (registers the ds.granflow accessor; light, no matplotlib)

from ._backend import DEFAULT_CACHE_BYTES, dataset_from_source, open_field_source

__all__ = ["open"]

def open(path: str | os.PathLike, *, bin_size: float = 2.5, bead_diameter: float | None = None,
         particle_density: float | None = None, frames=None, chunks=None,
         method: str = "full", min_count: int = 4, units: dict | None = None,
         particle_group: str | None = None, extent=None, wall_contacts: bool = True,
         cache_bytes: int = DEFAULT_CACHE_BYTES) -> xr.Dataset:
    """Open an H5MD trajectory as per-snapshot continuum fields on the (x, z) bin grid.

    Returns at once: only metadata is read. Each variable is computed on demand for the
    frames asked for (``ds.isel(time=slice(0, 10)).pressure.values`` reads and bins ten
    frames), and all variables of a frame share one binning (a per-file cache). The
    Dataset follows DESIGN.md's contract (dims ``time, x, z, i, j``; coords ``step``,
    ``frame``, ``inside``, ``bin_volume``; ``units`` and ``long_name`` on every variable;
    the ``moment_*`` sums kept, so :func:`granflow.fields.pool` pools exactly) and carries
    the scene's ``/parameters`` as attributes. This is
    ``xarray.open_dataset(path, engine="granflow", ...)``.

    Parameters
    ----------
    path : str, os.PathLike or a list of them
        An H5MD trajectory: granflow's (docs/h5md.rst) or another writer's (MDAnalysis's
        H5MDWriter, ...), converted to SI from its ``unit`` attributes. A list or tuple of
        runs at different speeds of one drum opens as one Dataset with an ``rpm``
        dimension (:func:`granflow.open_sweep`).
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

    Returns
    -------
    xarray.Dataset
        Fields of DESIGN.md's contract; ``attrs["notes"]`` says why a field is absent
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
        from granflow.sweep import open_sweep

        if frames is not None:
            raise TypeError(
                "frames= selects snapshots of one run; for several runs use "
                "granflow.open_sweep(paths, first_frame=K) to skip a transient"
            )
        return open_sweep(
            path, bin_size=bin_size, chunks=chunks, bead_diameter=bead_diameter,
            particle_density=particle_density, method=method,
            min_count=min_count, units=units, particle_group=particle_group, extent=extent,
            wall_contacts=wall_contacts, cache_bytes=cache_bytes,
        )
    kwargs = dict(
        bin_size=bin_size, bead_diameter=bead_diameter, particle_density=particle_density,
        frames=frames, method=method, min_count=min_count, units=units,
        particle_group=particle_group, extent=extent, wall_contacts=wall_contacts,
        cache_bytes=cache_bytes,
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
