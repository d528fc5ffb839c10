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

import os
import pathlib
import warnings

import h5py
import numpy as np

from granflow.errors import (
    ConcurrentWriteWarning,
    NotHDF5Error,
    TrajectoryError,
    TrajectoryFormatError,
    TruncatedFileError,
)

from .layout import GRANFLOW_MODULE

__all__ = ["open_trajectory", "open_run", "is_granflow", "decode_attr", "attrs_to_dict"]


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
            # a running simulation holds the write lock: read what it has flushed
            warnings.warn(
                f"{path}: the file is open for writing by another process (a running "
                "simulation?); reading it without HDF5 file locking. Frames written after "
                "this point are not seen; reopen to get them.",
                ConcurrentWriteWarning, stacklevel=4,
            )
            try:
                return h5py.File(path, "r", locking=False)
            except OSError as exc2:
                msg = str(exc2)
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
        f = h5py.File(path, mode)
    except OSError as exc:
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
