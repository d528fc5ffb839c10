"""The scene a run was simulated from: :func:`scene`.

A Dataset of :func:`granflow.open` carries the scene's parameters as attributes (bead
diameter, particle density, period, drum radius and speed, ...; :doc:`/dataset`), not the
scene itself: the scene's JSON holds every bead's initial state (about 1 MB for the scaled
drum's 7320 beads), and as an attribute it was copied onto every pooled, selected or
stacked Dataset. :func:`scene` reads it from the file instead, when it is wanted.
"""

from __future__ import annotations

import json
import os
from typing import TYPE_CHECKING

import numpy as np

from granflow.errors import MissingDataError, SceneError
from granflow.h5md import layout, read_parameters, read_scene

if TYPE_CHECKING:
    import xarray as xr

    from granflow.dem import Scene

__all__ = ["scene"]


def scene(source: str | os.PathLike | xr.Dataset, *, rpm: float | None = None) -> Scene:
    """The scene a granflow run was simulated from, read from its ``/parameters/scene``.

    Parameters
    ----------
    source : str, os.PathLike or xarray.Dataset
        A run file; or a Dataset of :func:`granflow.open` (pooled or selected too: its
        ``attrs["source"]`` names the file); or one of :func:`granflow.open_sweep`, whose
        ``attrs["runs"]`` lists the files (pick one with ``rpm``).
    rpm : float, optional
        The drum speed (rpm) of the run to read from a sweep Dataset; not needed once the
        Dataset holds one speed (``ds.sel(rpm=35)``).

    Returns
    -------
    granflow.dem.Scene
        The scene as it was simulated, bead arrays included: ``scene(path).to_json()`` is
        the text the run stored. For the state of a later frame, to restart from it, use
        :meth:`granflow.dem.Scene.from_run`.

    Raises
    ------
    MissingDataError
        The file stores no scene (another writer's H5MD file).
    SceneError
        ``/parameters/scene`` holds no granflow scene: an imported run (LAMMPS, ...) stores
        its import record there.
    ValueError
        The Dataset names no file (one built by hand), or a sweep Dataset holds several
        speeds and ``rpm`` picks none of them.

    Examples
    --------
    >>> ds = granflow.open("run.h5")                                # doctest: +SKIP
    >>> granflow.readers.scene(ds).n_beads                          # doctest: +SKIP
    7320
    >>> granflow.readers.scene("run.h5").drum.rpm                   # doctest: +SKIP
    35.0
    """
    if isinstance(source, (str, os.PathLike)):
        path = os.fspath(source)
    elif hasattr(source, "attrs"):  # a Dataset (xarray is not imported just to check)
        path = _run_path(source, rpm)
    else:
        raise TypeError(
            f"scene() takes a run file's path or a granflow Dataset; got {type(source).__name__}"
        )
    text = read_scene(path)
    if text is None:
        raise MissingDataError(
            f"{path}: no {layout.SCENE}; only runs simulated by granflow store their scene "
            "(the Dataset's attributes hold what /parameters the file has)"
        )
    data = json.loads(text)
    if isinstance(data, dict) and "importer" in data:
        raise SceneError(
            f"{path}: imported by {data['importer']}, not simulated by granflow; "
            f"{layout.SCENE} holds the import record (granflow.h5md.read_scene(path)), "
            "not a scene"
        )
    # imported here: granflow.dem pulls in the numba engine, which reading fields never needs
    from granflow.dem import Scene

    return Scene.from_dict(data, source=f"{path} {layout.SCENE}")


def _run_path(ds: xr.Dataset, rpm: float | None) -> str:
    """The run file a Dataset was opened from (for a sweep, the run at ``rpm``)."""
    if "source" in ds.attrs:
        return str(ds.attrs["source"])
    runs = ds.attrs.get("runs")
    if not runs:
        raise ValueError(
            "the Dataset names no run file (no attrs['source'] or attrs['runs']; built by "
            "hand?); pass the run file's path instead"
        )
    if rpm is None:
        speeds = np.atleast_1d(ds["rpm"].values) if "rpm" in ds.coords else np.array([])
        if speeds.size != 1:
            raise ValueError(
                f"the Dataset stacks {len(runs)} runs (rpm {speeds.tolist()}); say which "
                "with rpm=, e.g. scene(ds, rpm=" + (f"{speeds[0]:g})" if speeds.size else "35)")
            )
        rpm = float(speeds[0])
    # the runs' own /parameters say their speeds (attributes only: nothing else is read)
    found = {float(read_parameters(p).get("drum_rpm", np.nan)): p for p in runs}
    for r, p in found.items():
        if np.isclose(r, rpm):
            return str(p)
    raise ValueError(
        f"no run at {rpm:g} rpm in the Dataset's runs; their speeds are {sorted(found)} rpm"
    )
