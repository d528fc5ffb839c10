"""Exceptions raised by granflow's readers (defined in :mod:`granflow.errors`).

Every exception is a :class:`TrajectoryError` (a :class:`ValueError` and a
:class:`granflow.errors.GranflowError`), and every message names the file, the dataset and
the problem, then says how to fix it.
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

__all__ = [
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
