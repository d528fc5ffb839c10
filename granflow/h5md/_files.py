"""Opening trajectory files: h5py's errors turned into granflow's, in one place.

Two doors, because the two kinds of callers need different promises:

* :func:`open_trajectory` opens any HDF5 file read-only for the readers (a foreign H5MD
  file included), and reads the committed frames of a live run when the writer holds
  HDF5's file lock;
* :func:`open_run` opens a file granflow itself wrote (``/h5md/modules/granflow``
  present), read-only or for appending: the checkpoint, ``--resume`` and the frame count
  refuse any other file.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import os
import pathlib
import warnings

try:  # HDF5 locks files with flock(2) where the platform has it
    import fcntl
except ImportError:  # pragma: no cover - Windows: no way to ask, the checks pass
    fcntl = None

import h5py
import numpy as np

from granflow.errors import (
    ConcurrentWriteWarning,
    CorruptFileError,
    DiskFullError,
    LiveRunError,
    NotHDF5Error,
    TrajectoryError,
    TrajectoryFormatError,
    TruncatedFileError,
)

from .layout import GRANFLOW_MODULE

__all__ = [
    "open_trajectory",
    "open_run",
    "is_granflow",
    "decode_attr",
    "attrs_to_dict",
    "is_live",
    "refuse_live",
    "structural_errors",
    "guarded",
    "is_disk_full",
    "out_of_space",
    "disk_full_error",
]


# what h5py and numpy raise on a damaged structure: a link loop (RuntimeError), a dangling
# or external link (KeyError), a group where a dataset belongs (TypeError), text where
# numbers belong (ValueError), a scalar where an array belongs (IndexError, ValueError),
# a non-UTF-8 attribute (UnicodeDecodeError), an out-of-range integer (OverflowError)
_STRUCTURAL = (
    KeyError,
    RuntimeError,
    TypeError,
    ValueError,
    IndexError,
    UnicodeError,
    OverflowError,
    AttributeError,
    OSError,
)


@contextlib.contextmanager
def structural_errors(path, what: str, *, index_errors: bool = True):
    """Turn the errors of a damaged file's structure into :class:`CorruptFileError`.

    granflow's own refusals (:class:`TrajectoryError`) and a missing file pass through;
    with ``index_errors=False`` an :class:`IndexError` (a frame out of range, the caller's
    mistake) does too.
    """
    try:
        yield
    except (TrajectoryError, FileNotFoundError, MemoryError):
        raise
    except _STRUCTURAL as exc:
        if isinstance(exc, IndexError) and not index_errors:
            raise
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise CorruptFileError(
            f"{path}: the file is damaged: {what} met {type(exc).__name__} ({detail}). "
            "Fix: restore the file from a copy or rerun the simulation; the frames before "
            "the damage may still be readable with frames=slice(0, n)"
        ) from exc


def guarded(what: str, *, index_errors: bool = True):
    """Decorate a reading method or function (first argument: the path or an object with
    ``filename``) with :func:`structural_errors`."""

    def wrap(func):
        @functools.wraps(func)
        def inner(first, *args, **kwargs):
            path = getattr(first, "filename", first)
            with structural_errors(path, what, index_errors=index_errors):
                return func(first, *args, **kwargs)

        return inner

    return wrap


def is_live(path) -> bool:
    """Whether some process holds HDF5's write lock on ``path`` (a run is writing it).

    HDF5 takes an exclusive ``flock`` on a file it opens for writing and a shared one for
    reading, and keeps it until the file is closed; a shared lock we cannot get therefore
    means a writer. False where it cannot be told (no file, no ``flock`` on the platform or
    the file system, ``HDF5_USE_FILE_LOCKING=FALSE`` in the writer).
    """
    if fcntl is None:
        return False
    try:
        fd = os.open(os.fspath(path), os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:  # a file system without flock: cannot tell
        return False
    finally:
        os.close(fd)  # releases our shared lock with the descriptor
    return False


def refuse_live(path, action: str) -> None:
    """Raise :class:`LiveRunError` when a running process writes ``path``."""
    if is_live(path):
        raise LiveRunError(
            f"{path}: is being written by a running process (it holds the HDF5 write lock); "
            f"{action} would destroy that run. Fix: wait for it to finish, or stop it "
            "(Ctrl-C) and continue it later with granflow simulate --resume; or write to "
            "another path"
        )


def is_disk_full(exc: BaseException) -> bool:
    """Whether an h5py/OS error is the file system running out of space (or quota)."""
    if isinstance(exc, DiskFullError):
        return True
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return True
    text = str(exc).lower()
    return "no space left" in text or "disk quota" in text


def out_of_space(exc: BaseException, path, margin: int = 64 * 1024) -> bool:
    """Whether a failed write on ``path`` is the disk being full.

    HDF5 reports ENOSPC on its error stack, but h5py often raises only the outermost
    message ("Unable to flush file's cached information"), so the free space is asked too.
    """
    if is_disk_full(exc):
        return True
    if not isinstance(exc, (OSError, RuntimeError)):
        return False
    try:
        st = os.statvfs(os.fspath(path))
    except (OSError, AttributeError):
        return False
    return st.f_bavail * st.f_frsize < margin


def disk_full_error(path, when: str) -> DiskFullError:
    """The one-line error of a full file system, naming the file and the fix."""
    return DiskFullError(
        f"{path}: no space left on device while {when}; the frames committed before stay "
        "readable. Fix: free space (or move the file to a larger disk) and continue with "
        f"granflow simulate --resume {path}"
    )


def open_trajectory(path) -> h5py.File:
    """Open ``path`` read-only, turning h5py's errors into :class:`TrajectoryError` s."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(
            f"{path}: no such file. Fix: check the path (granflow.simulate writes the "
            "trajectory where its second argument says)."
        )
    if os.path.isdir(path):
        raise NotHDF5Error(f"{path}: is a directory, not an HDF5 (H5MD) trajectory file.")
    if not h5py.is_hdf5(path):
        size = os.path.getsize(path)
        raise NotHDF5Error(
            f"{path}: not an HDF5 file (no HDF5 signature in its {size} bytes); granflow "
            "reads H5MD trajectories, which are HDF5. Fix: pass the .h5 file written by "
            "granflow.simulate or another H5MD writer."
        )
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        msg = str(exc)
        if "unable to lock file" in msg:
            # a running simulation holds the write lock: read what it has committed
            warnings.warn(
                f"{path}: the file is open for writing by another process (a running "
                "simulation?); reading it without HDF5 file locking. Frames committed after "
                "this point are not seen: close this Dataset (ds.close()) and open the file "
                "again to get them.",
                ConcurrentWriteWarning,
                stacklevel=4,
            )
        elif "file locking flag values don't match" in msg:
            # this process already holds the file open without locking (an earlier open
            # of a live run); HDF5 shares one handle per file, so join it
            warnings.warn(
                f"{path}: is already open in this process without file locking (an earlier "
                "granflow.open or universe of it while a run wrote it); this handle shares "
                "that view, so frames committed since are not seen. Fix: close the first "
                "Dataset (ds.close()) and open the file again.",
                ConcurrentWriteWarning,
                stacklevel=4,
            )
        else:
            msg = None
        if msg is not None:
            try:
                return h5py.File(path, "r", locking=False)
            except OSError as exc2:
                msg = str(exc2)
        else:
            msg = str(exc)
        if "truncated" in msg or "eof" in msg.lower():
            raise TruncatedFileError(
                f"{path}: the HDF5 file is truncated ({msg}). It was cut off while being "
                "copied or written. Fix: copy it again from the source; a run killed "
                "mid-write leaves a readable file only if the writer flushed it, so rerun "
                "or resume the simulation."
            ) from None
        raise TrajectoryError(
            f"{path}: HDF5 could not open the file ({msg}). Fix: check that no other "
            "process holds it open for writing without SWMR, and that it is intact."
        ) from None


def open_run(path, mode: str = "r") -> h5py.File:
    """Open a trajectory written by granflow (``"r"`` or ``"r+"``); refuse any other file.

    Raises
    ------
    FileNotFoundError
        When ``path`` is not a file.
    TrajectoryFormatError
        When it is not HDF5 or lacks the ``granflow`` H5MD module.
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such trajectory file")
    try:
        try:
            f = h5py.File(path, mode)
        except OSError as exc:
            if mode != "r" or "unable to lock file" not in str(exc):
                raise
            # reading a live run: what it has committed (len(step)) is consistent
            f = h5py.File(path, mode, locking=False)
    except OSError as exc:
        if "unable to lock file" in str(exc) or (mode != "r" and is_live(path)):
            # never suggest --overwrite here: that is what would destroy the live run
            raise LiveRunError(
                f"{path}: is being written by a running process (it holds the HDF5 write "
                "lock), so it cannot be resumed or appended to now. Fix: wait for that run "
                "to finish, or stop it (Ctrl-C), then granflow simulate --resume "
                f"{path}"
            ) from None
        raise TrajectoryFormatError(
            f"{path}: cannot be opened as an HDF5 file ({exc}). If a run was killed while "
            "writing it, the last flushed state is lost; start a new run with "
            "--overwrite, or restore the file from a copy"
        ) from None
    if not is_granflow(f):
        f.close()
        raise TrajectoryFormatError(
            f"{path}: not a granflow trajectory (no {GRANFLOW_MODULE} group); only "
            "files written by granflow.simulate can be resumed"
        )
    return f


def is_granflow(f: h5py.File) -> bool:
    """Whether an open file declares the granflow H5MD module (granflow wrote it)."""
    return GRANFLOW_MODULE in f


def decode_attr(value):
    """An HDF5 attribute as the Python value it was written from (str, list, scalar)."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.ndarray) and value.dtype.kind in "OS":
        return [v.decode() if isinstance(v, bytes) else v for v in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    return value


def attrs_to_dict(attrs) -> dict:
    """All attributes of an HDF5 object, decoded by :func:`decode_attr`."""
    return {key: decode_attr(value) for key, value in attrs.items()}
