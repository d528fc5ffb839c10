"""Exceptions raised by granflow's readers.

Every exception is a :class:`TrajectoryError` (a :class:`ValueError`), so
``except ValueError`` keeps working, and every message names the file, the dataset and
the problem, then says how to fix it.
"""

from __future__ import annotations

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


class TrajectoryError(ValueError):
    """A trajectory file cannot be read as granflow expects (base class)."""


class NotHDF5Error(TrajectoryError):
    """The file is not an HDF5 file at all."""


class TruncatedFileError(TrajectoryError):
    """The HDF5 file is shorter than its own header says (cut off while copied or written)."""


class MissingDataError(TrajectoryError, KeyError):
    """A group or dataset the reader needs is absent."""

    # KeyError would quote the message; keep ValueError's plain str.
    __str__ = ValueError.__str__


class ShapeMismatchError(TrajectoryError):
    """Datasets disagree in shape (frames, particles, components)."""


class NonFiniteError(TrajectoryError):
    """A frame holds NaN or infinite values where finite numbers are required."""


class UnitError(TrajectoryError):
    """A ``unit`` attribute is missing, unparsable or of the wrong dimension."""


class MissingParameterError(TrajectoryError):
    """A scene parameter (bead diameter, particle density) is neither in the file nor given."""


class FieldCacheWarning(UserWarning):
    """Frames are binned more than once because the field cache is too small."""


class ConcurrentWriteWarning(UserWarning):
    """The file is being written by another process; it is read without file locking."""
