"""Readers of H5MD trajectories: an MDAnalysis reader, contacts, and ``granflow.open``.

Three modules, one job each, none importing another's caller: the xarray backend
(``_backend``: lazy fields of one file), the MDAnalysis side (``_mdanalysis``: reader,
topology parser, :func:`universe`) and ``_open`` (:func:`open`, :func:`open_sweep`).
All of them read files through :mod:`granflow.h5md`, the one home of the layout.

Continuum fields
----------------
:func:`open` (also ``granflow.open`` and ``xarray.open_dataset(path, engine="granflow")``)
returns at once an :class:`xarray.Dataset` of per-snapshot fields on the (x, z) bin grid
(the Dataset contract of :doc:`/dataset`), computed on demand::

    ds = granflow.open("run.h5")                      # reads metadata only
    ds.pressure.isel(time=slice(-10, None)).mean("time")   # bins the last 10 frames once
    ds = granflow.open("run.h5", chunks={"time": 10})  # dask: one task per 10 frames

Each frame is read (:class:`~granflow.h5md.H5MDSource`), binned (:func:`granflow.fields.frame_moments`)
and derived (:func:`granflow.fields.derive`) once for all variables: without ``chunks``
a per-file cache (a quarter of RAM at most, ``cache_bytes=``) shares it, with ``chunks``
the dask graph does. Bin size is in bead diameters (``bin_size=2.5``); the grid covers
the drum (``/parameters`` ``drum_radius``, ``period``) or the beads' extent. The scene's
``/parameters`` are the Dataset's attributes; ``attrs["notes"]`` says what was absent or
assumed. The scene itself, bead arrays and all, stays in the file: :func:`scene` reads it
(``granflow.readers.scene(ds)`` or ``scene("run.h5")``).

:func:`open_sweep` (also ``granflow.open_sweep``) stacks the runs of a sweep on an ``rpm``
dimension: a folder written by ``granflow sweep`` (:func:`sweep_paths` lists its run files;
its manifest :data:`SWEEP_MANIFEST` says which seeds it holds) or a list of run files.

MDAnalysis
----------
:func:`universe` gives an :class:`MDAnalysis.Universe` that streams one frame at a time,
in SI units (m, s, m s-1, N), with radii, masses and species from the file and each
frame's contacts in ``ts.data["contacts"]`` (:class:`Contacts`); MDAnalysis analyses run
on it unchanged (give their length parameters in metres)::

    u = granflow.readers.universe("run.h5")
    for ts in u.trajectory:
        c = ts.data["contacts"]     # c.pairs (M, 2), c.force (M, 3) [N], c.branch (M, 3) [m]

``format="GRANFLOW"`` and ``topology_format="GRANFLOW"`` select the same reader and
parser in ``MDAnalysis.Universe``. :func:`contacts` reads one frame's contacts directly.

Other writers' files
--------------------
Any H5MD file with positions opens (MDAnalysis's H5MDWriter: ``/particles/trajectory``,
Angstrom, ps): values are converted to SI from the ``unit`` attributes (``units=``
overrides them). Pass ``bead_diameter`` and ``particle_density`` when ``/parameters``
lacks them; fields that need absent data (contacts, radii) are absent, with a note.

Other engines and MDAnalysis Universes
--------------------------------------
:mod:`granflow.readers.lammps` (LAMMPS and LIGGGHTS dumps) and :mod:`granflow.readers.yade`
(frames of a YADE run, written inside YADE by :mod:`granflow.readers.yade_export`) convert
other engines' runs into the layout, contacts included. :func:`open` also takes an
``MDAnalysis.Universe`` of any format MDAnalysis reads (``units=`` for readers that do not
convert units, such as LAMMPSDUMP; LAMMPS contacts with ``contacts=``): see
``docs/importers.rst``.

Errors
------
Bad files raise a :class:`TrajectoryError` (a :class:`ValueError`) subclass naming the
file, the dataset, the problem and the fix: :class:`NotHDF5Error`,
:class:`TruncatedFileError`, :class:`MissingDataError`, :class:`ShapeMismatchError`,
:class:`NonFiniteError` (NaN positions), :class:`UnitError`,
:class:`MissingParameterError`. A trailing partial frame of a killed run (values longer
than ``position/step``) is ignored.
"""

from granflow.errors import (
    ConcurrentWriteWarning,
    FieldCacheWarning,
    MissingDataError,
    MissingParameterError,
    NonFiniteError,
    NotHDF5Error,
    ShapeMismatchError,
    TrajectoryError,
    TruncatedFileError,
    UnitError,
)
from granflow.h5md import SI_UNITS, Contacts, H5MDSource

from ._contacts import contacts
from ._mdanalysis import GranflowParser, GranflowReader, universe
from ._scene import scene

__all__ = [
    "universe",
    "contacts",
    "open",
    "open_sweep",
    "sweep_paths",
    "SWEEP_MANIFEST",
    "scene",
    "Contacts",
    "H5MDSource",
    "GranflowReader",
    "GranflowParser",
    "SI_UNITS",
    "TrajectoryError",
    "NotHDF5Error",
    "TruncatedFileError",
    "MissingDataError",
    "ShapeMismatchError",
    "NonFiniteError",
    "UnitError",
    "MissingParameterError",
    "FieldCacheWarning",
    "ConcurrentWriteWarning",
]


_OPEN_NAMES = ("open", "open_sweep", "sweep_paths", "SWEEP_MANIFEST")


def __getattr__(name):
    # granflow.open pulls in xarray and the fields kernels: import it on first use
    if name in _OPEN_NAMES:
        from . import _open

        return getattr(_open, name)
    raise AttributeError(f"module 'granflow.readers' has no attribute {name!r}")
