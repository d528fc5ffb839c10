"""The restart checkpoint of a granflow trajectory: write, find, read.

The integrator's complete state after the last snapshot lives under ``/granflow`` in one
of two slots, :data:`~granflow.h5md.layout.CHECKPOINT_SLOTS`; the soft link
:data:`~granflow.h5md.layout.CHECKPOINT_LINK` names the newest complete one. A new state
is written into the other slot, flushed, marked ``complete``, and only then does the link
move, so a kill during a checkpoint leaves the previous one intact (docs/h5md.rst,
section *Writer*). Scalars of the state are attributes of the slot, arrays are datasets.
"""

from __future__ import annotations

import pathlib
from collections.abc import Mapping
from typing import Any

import h5py
import numpy as np

from granflow.errors import TrajectoryFormatError

from ._files import decode_attr, open_run
from .layout import CHECKPOINT_LINK, CHECKPOINT_SLOTS

__all__ = ["write_checkpoint", "read_checkpoint", "has_checkpoint", "complete_slots",
           "read_slot", "point_link"]

# slot attributes that are the double buffer's own bookkeeping, not part of the state
_SLOT_FLAGS = ("complete", "checkpoint_step")
#: most rows in one chunk of a checkpoint array
_MAX_CHUNK_ROWS = 1 << 14


def write_checkpoint(f: h5py.File, state: Mapping[str, Any], step: int) -> None:
    """Store ``state`` as the newest checkpoint of the open file ``f``, crash-safely.

    Parameters
    ----------
    f : h5py.File
        Open for writing.
    state : dict
        Arrays, ints, floats, bools or strings; keys are non-empty and hold no ``/``.
    step : int
        The integrator step the state was taken at (the slot's ``checkpoint_step``).
    """
    current = f.get(CHECKPOINT_LINK, getlink=True)
    active = current.path if isinstance(current, h5py.SoftLink) else None
    slot_path = CHECKPOINT_SLOTS[1] if active == CHECKPOINT_SLOTS[0] else CHECKPOINT_SLOTS[0]
    slot = f.require_group(slot_path)
    slot.attrs["complete"] = False
    f.flush()
    for key in list(slot.attrs):
        if key not in _SLOT_FLAGS and key not in state:
            del slot.attrs[key]
    for key in list(slot):
        if key not in state:
            del slot[key]
    for key, value in state.items():
        if not isinstance(key, str) or not key or "/" in key:
            raise ValueError(f"checkpoint key {key!r} must be a non-empty string without '/'")
        arr = None if isinstance(value, (str, bool, int, float, np.generic)) else np.asarray(value)
        if arr is None or arr.ndim == 0:
            if arr is not None and arr.dtype.kind not in "biuf":
                raise TypeError(f"checkpoint[{key!r}] has dtype {arr.dtype}; expected a number")
            if key in slot:
                del slot[key]
            slot.attrs[key] = value if arr is None else arr[()]
            continue
        if arr.dtype.kind not in "biuf":
            raise TypeError(
                f"checkpoint[{key!r}] has dtype {arr.dtype}; expected a numeric array"
            )
        if key in slot.attrs:
            del slot.attrs[key]
        ds = slot.get(key)
        if ds is not None and (
            ds.dtype != arr.dtype or ds.shape[1:] != arr.shape[1:] or ds.maxshape[0] is not None
        ):
            del slot[key]
            ds = None
        if ds is None:
            trailing = arr.shape[1:]
            if all(trailing):
                rows = max(1, min(arr.shape[0], _MAX_CHUNK_ROWS))
                ds = slot.create_dataset(
                    key, shape=arr.shape, maxshape=(None, *trailing), dtype=arr.dtype,
                    chunks=(rows, *trailing),
                )
            else:  # a zero-width array: nothing to chunk, store as is
                slot.create_dataset(key, data=arr)
                continue
        elif ds.shape[0] != arr.shape[0]:
            ds.resize(arr.shape[0], axis=0)
        if arr.size:
            ds[...] = arr
    slot.attrs["checkpoint_step"] = step
    f.flush()
    slot.attrs["complete"] = True
    f.flush()
    if CHECKPOINT_LINK in f or isinstance(current, h5py.SoftLink):
        del f[CHECKPOINT_LINK]
    f[CHECKPOINT_LINK] = h5py.SoftLink(slot_path)
    f.flush()


def complete_slots(f: h5py.File) -> list[tuple[int, str]]:
    """(step, slot path) of the checkpoint slots whose data was fully written, oldest first."""
    slots = []
    for slot in CHECKPOINT_SLOTS:
        if slot in f and bool(f[slot].attrs.get("complete", False)):
            slots.append((int(f[slot].attrs["checkpoint_step"]), slot))
    return sorted(slots)


def point_link(f: h5py.File, slot_path: str) -> None:
    """Make :data:`CHECKPOINT_LINK` name ``slot_path`` (a kill may have left it elsewhere)."""
    link = f.get(CHECKPOINT_LINK, getlink=True)
    if not (isinstance(link, h5py.SoftLink) and link.path == slot_path):
        if link is not None:
            del f[CHECKPOINT_LINK]
        f[CHECKPOINT_LINK] = h5py.SoftLink(slot_path)


def read_slot(group: h5py.Group) -> dict[str, Any]:
    """The state stored in one slot, as it was given to :func:`write_checkpoint`."""
    state: dict[str, Any] = {}
    for key, value in group.attrs.items():
        if key in _SLOT_FLAGS:
            continue
        state[key] = decode_attr(value)
    for key, ds in group.items():
        state[key] = ds[()]
    return state


def has_checkpoint(path) -> bool:
    """Whether a granflow trajectory holds a complete checkpoint to resume from.

    Reads only the checkpoint slots' flags, not their arrays. False for a run killed
    before its first checkpoint was complete, or a file that is not a readable trajectory.

    Examples
    --------
    >>> has_checkpoint("no-such-run.h5")
    False
    """
    try:
        with open_run(pathlib.Path(path), "r") as f:
            return bool(complete_slots(f))
    except (TrajectoryFormatError, OSError):
        return False


def read_checkpoint(path) -> dict[str, Any]:
    """The integrator state stored by the last complete checkpoint of a trajectory.

    Parameters
    ----------
    path : str or path-like
        A granflow H5MD file.

    Returns
    -------
    dict
        Arrays and scalars exactly as they were given to
        :meth:`~granflow.h5md.TrajectoryWriter.write_checkpoint`.

    Raises
    ------
    TrajectoryFormatError
        When the file holds no complete checkpoint.
    """
    path = pathlib.Path(path)
    with open_run(path, "r") as f:
        slots = complete_slots(f)
        if not slots:
            raise TrajectoryFormatError(
                f"{path}: holds no complete checkpoint under /granflow (the run was killed "
                "before its first snapshot was written); start it again with --overwrite"
            )
        return read_slot(f[slots[-1][1]])

