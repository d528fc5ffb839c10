"""Readers of H5MD trajectories: an MDAnalysis reader, contacts, and ``granflow.open``.

* :func:`universe` — an :class:`MDAnalysis.Universe` streaming one frame at a time, in SI
  units, topology (radii, masses, species) from the file; MDAnalysis's ``format`` and
  ``topology_format`` ``"GRANFLOW"`` select the same reader and parser.
* :func:`contacts` — one frame's bead-bead and bead-wall contacts.
* :func:`open` — lazy continuum fields (an :class:`xarray.Dataset`); also
  ``xarray.open_dataset(path, engine="granflow")``.

Errors are :class:`TrajectoryError` subclasses (all :class:`ValueError`).
"""

from ._errors import (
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
from ._h5md_reader import SI_UNITS, Contacts, GranflowReader, H5MDSource
from ._universe import GranflowParser, universe
from ._contacts import contacts

__all__ = [
    "universe",
    "contacts",
    "open",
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
]


def __getattr__(name):
    # granflow.open pulls in xarray and the fields kernels: import it on first use
    if name == "open":
        from ._open import open

        return open
    raise AttributeError(f"module 'granflow.readers' has no attribute {name!r}")
