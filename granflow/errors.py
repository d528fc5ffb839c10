"""The exceptions and warnings of granflow, in one hierarchy.

Every exception granflow raises on purpose is a :class:`GranflowError`, so a notebook or a
pipeline can catch the library's refusals with one ``except`` clause. Each concrete class
also derives from the built-in class its callers caught before the hierarchy existed
(:class:`ValueError`, and :class:`KeyError` for a missing dataset), so existing
``except ValueError`` code keeps working.

Messages name the file (or object), the field and the fix. The families:

* the trajectory file: :class:`TrajectoryError` and its subclasses, raised by the file
  format layer (:mod:`granflow.h5md`), the readers and ``granflow.open``;
  :class:`TrajectoryFormatError` is the writer's member of that family;
* the inputs of a run: :class:`SceneError`, :class:`TimeStepError` (and
  :class:`UnstableRunError`, a run that blew up);
* the analyses: :class:`FitError` (constitutive fits), :class:`FeatureError` (flow
  features);
* orchestration: :class:`SweepError`.

This module imports nothing from granflow: it is the bottom of the layer stack.
"""

from __future__ import annotations

__all__ = [
    "GranflowError",
    "GranflowWarning",
    "TrajectoryError",
    "TrajectoryFormatError",
    "LiveRunError",
    "DiskFullError",
    "CheckpointError",
    "NotHDF5Error",
    "TruncatedFileError",
    "CorruptFileError",
    "MissingDataError",
    "ShapeMismatchError",
    "NonFiniteError",
    "UnitError",
    "MissingParameterError",
    "GridSizeError",
    "SceneError",
    "TimeStepError",
    "UnstableRunError",
    "FitError",
    "FeatureError",
    "SweepError",
    "TimeStepWarning",
    "FieldCacheWarning",
    "ConcurrentWriteWarning",
    "LongRunWarning",
    "EscapedBeadsWarning",
    "CentrifugeWarning",
]


class GranflowError(Exception):
    """Base class of every exception granflow raises on purpose."""


class GranflowWarning(UserWarning):
    """Base class of granflow's warnings."""


# ------------------------------------------------------------------ the trajectory file
class TrajectoryError(GranflowError, ValueError):
    """A trajectory file cannot be read or written as granflow expects (base class)."""


class TrajectoryFormatError(TrajectoryError):
    """A granflow H5MD file cannot be written, appended to or resumed as asked."""


class LiveRunError(TrajectoryFormatError):
    """The file is being written by a running simulation (it holds HDF5's write lock), or
    it was replaced under a running one; overwriting or resuming it would destroy the run."""


class DiskFullError(TrajectoryFormatError, OSError):
    """The trajectory's file system has no space left; the frames committed before stay
    readable and resumable."""

    __str__ = ValueError.__str__


class CheckpointError(TrajectoryFormatError):
    """A checkpoint slot holds arrays of the wrong shape, range or finiteness; the message
    says whether the previous slot is sound."""


class NotHDF5Error(TrajectoryError):
    """The file is not an HDF5 file at all."""


class TruncatedFileError(TrajectoryError):
    """The HDF5 file is shorter than its own header says (cut off while copied or written)."""


class CorruptFileError(TrajectoryError):
    """The file's structure is not what HDF5 or the layout allows: a link loop, a dangling
    or external link, a group where a dataset belongs, text where numbers belong, a
    non-UTF-8 attribute."""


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


class GridSizeError(TrajectoryError):
    """The bin grid the file's geometry (drum radius, extent, bin size) asks for would not
    fit in memory; the message gives its size."""


# ------------------------------------------------------------------ the inputs of a run
class SceneError(GranflowError, ValueError):
    """An impossible scene (raised before anything runs)."""


class TimeStepError(GranflowError, ValueError):
    """A time step above the stability limit."""


class UnstableRunError(TimeStepError, FloatingPointError):
    """A run whose integration blew up (positions NaN, infinite or too large for the
    neighbour grid); the trajectory keeps every frame before. Also a FloatingPointError,
    what granflow raised before."""


# ------------------------------------------------------------------ the analyses
class FitError(GranflowError, ValueError):
    """A law could not be fitted; the message says why and what to change.

    ``reason`` names the failure for programs: ``"too_few_bins"``, ``"no_spread"``,
    ``"invalid_data"``, ``"at_bound"``, ``"not_identifiable"``, ``"not_converged"``,
    ``"no_start"`` or ``"all_failed"`` (every entry of a ``by=`` fit).
    """

    def __init__(self, message: str, reason: str = "unspecified"):
        super().__init__(message)
        self.reason = reason


class FeatureError(GranflowError, ValueError):
    """A flow feature cannot be computed from the data given; the message says why.

    Raised for input that is not of the granflow Dataset contract, for an empty or static
    bed, for too few points, and for fits that are undefined (collinear points, no spread).
    """


# ------------------------------------------------------------------ orchestration
class SweepError(GranflowError, ValueError):
    """A sweep that cannot run as asked (bad speeds, a folder holding another sweep)."""


# ------------------------------------------------------------------ warnings
class TimeStepWarning(GranflowWarning):
    """A time step that resolves contacts poorly (tc/dt small)."""


class FieldCacheWarning(GranflowWarning):
    """Frames are binned more than once because the field cache is too small."""


class ConcurrentWriteWarning(GranflowWarning):
    """The file is being written by another process; it is read without file locking."""


class LongRunWarning(GranflowWarning):
    """A run whose plan is so many steps (over 10^8) that it looks hung; says the estimate."""


class EscapedBeadsWarning(GranflowWarning):
    """Beads outside the drum (a run that blew up) or outside the bin grid (not counted)."""


class CentrifugeWarning(GranflowWarning):
    """A drum turning above Froude number 1 (``omega^2 R / g``): the bed slips, cataracts
    or centrifuges into a ring; a valid run, but one without a flowing layer."""
