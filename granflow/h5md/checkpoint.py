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

from granflow.errors import CheckpointError, TrajectoryFormatError

from ._files import decode_attr, open_run
from .layout import CHECKPOINT_LINK, CHECKPOINT_SLOTS

__all__ = [
    "write_checkpoint",
    "read_checkpoint",
    "has_checkpoint",
    "complete_slots",
    "read_slot",
    "point_link",
    "check_state",
    "usable_slot",
    "check_other_slot",
    "discard_newest",
]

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
            raise TypeError(f"checkpoint[{key!r}] has dtype {arr.dtype}; expected a numeric array")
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
                    key,
                    shape=arr.shape,
                    maxshape=(None, *trailing),
                    dtype=arr.dtype,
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
        try:
            if slot in f and bool(f[slot].attrs.get("complete", False)):
                slots.append((int(f[slot].attrs["checkpoint_step"]), slot))
        except (KeyError, OSError, RuntimeError, ValueError):
            # a slot whose write was cut off by a full disk, its header past the end of
            # the file ("addr overflow"): not complete; the other slot is the checkpoint
            continue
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


# ------------------------------------------------------------------ validation
# The DEM engine's state, as it stores it: bead arrays of N rows, the neighbour list in CSR
# form (start: N + 1 offsets into nbr), per-pair, per-bead and per-(bead, wall) contact
# history. The kernels index with these arrays without bounds checks (numba), so a damaged
# slot must be refused here: an out-of-range neighbour index was a SIGSEGV, a short
# velocity array a SIGABRT (issue 14 row 7).
_BEAD_VECTORS = ("x", "v", "f", "x_ref")  # (N, 3), finite
_OPTIONAL_BEAD_VECTORS = ("w", "tq")  # (N, 3) with rotations, else (0, 3)
_FLAGS = ("touch", "drum_touch", "wall_touch")  # 0 or 1


def check_state(state: Mapping[str, Any], n_beads: int, where: str) -> None:
    """Refuse a checkpoint state whose arrays the integrator cannot trust.

    Checks what the engine's kernels assume without checking: shapes (bead arrays of
    ``n_beads`` rows, the neighbour list and its history of one length), index ranges
    (``start``, ``nbr``, ``order``, ``bead_order``), finiteness (positions, velocities, forces, history),
    0/1 contact flags and positive ``dt``. Keys the engine did not write are not checked.

    Raises
    ------
    CheckpointError
        Naming ``where`` (the file and slot), the array and what is wrong.
    """

    def bad(name: str, what: str):
        raise CheckpointError(f"{where}: checkpoint array {name!r} {what}; the slot is damaged")

    def arr(name: str) -> np.ndarray | None:
        if name not in state:
            return None
        a = np.asarray(state[name])
        if a.dtype.kind not in "biuf":
            bad(name, f"has dtype {a.dtype}, not a real number type")
        return a

    def vectors(name: str, rows: tuple[int, ...]) -> None:
        a = arr(name)
        if a is None:
            return
        if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] not in rows:
            bad(name, f"has shape {a.shape}; expected ({' or '.join(map(str, rows))}, 3)")
        if not np.isfinite(a).all():
            bad(name, f"holds {int((~np.isfinite(a)).sum())} NaN or infinite value(s)")

    n = int(n_beads)
    for name in _BEAD_VECTORS:
        vectors(name, (n,))
    for name in _OPTIONAL_BEAD_VECTORS:
        vectors(name, (n, 0))
    w, tq = arr("w"), arr("tq")
    if w is not None and tq is not None and w.shape != tq.shape:
        bad("tq", f"has shape {tq.shape} but 'w' has {w.shape}")
    start, nbr = arr("start"), arr("nbr")
    m = None
    if nbr is not None:
        if nbr.ndim != 1 or nbr.dtype.kind not in "iu":
            bad("nbr", f"has shape {nbr.shape} and dtype {nbr.dtype}; expected (M,) integers")
        m = nbr.shape[0]
        if m and (int(nbr.min()) < 0 or int(nbr.max()) >= n):
            bad("nbr", f"holds bead indices outside [0, {n}) (min {nbr.min()}, max {nbr.max()})")
    if start is not None:
        if start.shape != (n + 1,) or start.dtype.kind not in "iu":
            bad(
                "start",
                f"has shape {start.shape} and dtype {start.dtype}; expected ({n + 1},) integers",
            )
        if int(start[0]) != 0 or (np.diff(start.astype(np.int64)) < 0).any():
            bad("start", "is not a non-decreasing list of offsets from 0")
        if m is not None and int(start[-1]) != m:
            bad("start", f"ends at {int(start[-1])} but 'nbr' has {m} entries")
    if m is not None:
        vectors("hist", (m, 0))
        touch = arr("touch")
        if touch is not None and touch.shape != (m,):
            bad("touch", f"has shape {touch.shape}; expected ({m},), one flag per neighbour")
    vectors("drum_hist", (n, 0))
    drum_touch = arr("drum_touch")
    if drum_touch is not None and drum_touch.shape not in ((n,), (0,)):
        bad("drum_touch", f"has shape {drum_touch.shape}; expected ({n},) or (0,)")
    wall_touch = arr("wall_touch")
    if wall_touch is not None:
        if wall_touch.ndim != 1 or (n and wall_touch.shape[0] % n):
            bad("wall_touch", f"has shape {wall_touch.shape}; expected (N * walls,) with N = {n}")
        vectors("wall_hist", (wall_touch.shape[0], 0))
    for name in _FLAGS:
        a = arr(name)
        # 0 apart, 1 in contact, 2 the step in which a contact ended (its dashpot's last share)
        if a is not None and a.size and not np.isin(a, (0, 1, 2)).all():
            bad(name, "holds values other than 0, 1 and 2 (contact flags)")
    for name in ("order", "bead_order"):  # the sort at the start, the re-sorts since
        order = arr(name)
        if order is not None and (
            order.shape != (n,)
            or order.dtype.kind not in "iu"
            or not np.array_equal(np.sort(order), np.arange(n))
        ):
            bad(name, f"is not a permutation of the {n} beads")
    for name, positive in (("dt", True), ("skin", True), ("time", False)):
        if name in state:
            try:
                value = float(state[name])
            except (TypeError, ValueError):
                bad(name, f"is {state[name]!r}, not a number")
            if not np.isfinite(value) or (value <= 0 if positive else value < 0):
                bad(name, f"is {value!r}; expected a finite number {'> 0' if positive else '>= 0'}")
    if "step" in state:
        step = state["step"]
        if (
            isinstance(step, (bool, np.bool_))
            or not isinstance(step, (int, np.integer))
            or step < 0
        ):
            bad("step", f"is {step!r}; expected an integer >= 0")


def _n_beads(f: h5py.File) -> int:
    from .layout import PARTICLES

    try:
        return int(f[PARTICLES]["radius"].shape[0])
    except (KeyError, TypeError, IndexError) as exc:
        raise TrajectoryFormatError(
            f"{f.filename}: lacks {PARTICLES}/radius ({exc}); the file is damaged"
        ) from None


def check_other_slot(f: h5py.File, path, slot_path: str) -> None:
    """Refuse to resume a file whose other slot (the next checkpoint's) cannot be opened.

    A write cut off by a full disk the writer did not foresee can leave that slot's header
    past the end of the file ("addr overflow"): HDF5 can neither rewrite nor delete it, so
    the run cannot go on in this file, although its frames and its checkpoint read.
    """
    for other in CHECKPOINT_SLOTS:
        if other == slot_path:
            continue
        try:
            if other in f:
                f[other].attrs.get("complete", False)
        except (KeyError, OSError, RuntimeError, ValueError) as exc:
            raise CheckpointError(
                f"{path}: {other} was cut off by a full disk ({exc}); HDF5 cannot rewrite it, "
                f"so the run cannot continue in this file (its frames and the checkpoint "
                f"{slot_path} read). Fix: continue from its last frame into a new file, "
                f"granflow simulate --from-run {path} -o NEW.h5 (not bit-identical), or "
                "start again with --overwrite"
            ) from None


def usable_slot(f: h5py.File, path) -> tuple[int, str, dict[str, Any]]:
    """(step, slot path, state) of the newest complete checkpoint, validated.

    Raises
    ------
    TrajectoryFormatError
        When no slot is complete.
    CheckpointError
        When the newest slot is damaged; the message says whether the previous slot is
        sound and how to resume from it (``granflow simulate --resume RUN --previous-checkpoint``).
    """
    slots = complete_slots(f)
    if not slots:
        raise TrajectoryFormatError(
            f"{path}: holds no complete checkpoint under /granflow (the run was killed "
            "before its first snapshot was complete); start it again with --overwrite"
        )
    n = _n_beads(f)
    step, slot = slots[-1]
    try:
        state = _read_slot_checked(f[slot])
        check_state(state, n, f"{path}: {slot} (step {step})")
    except CheckpointError as exc:
        if len(slots) > 1:
            pstep, pslot = slots[-2]
            try:
                check_state(_read_slot_checked(f[pslot]), n, f"{path}: {pslot}")
            except CheckpointError:
                raise CheckpointError(
                    f"{exc}, and so is the previous one ({pslot}); the run "
                    "cannot be resumed: start it again"
                ) from None
            raise CheckpointError(
                f"{exc}. The previous checkpoint ({pslot}, step {pstep}) is sound: resume "
                f"from it with granflow simulate --resume {path} --previous-checkpoint "
                f"(granflow.h5md.checkpoint.discard_newest({str(path)!r}) in Python)"
            ) from None
        raise CheckpointError(
            f"{exc}; no earlier checkpoint is left: start the run again"
        ) from None
    return step, slot, state


def _read_slot_checked(group: h5py.Group) -> dict[str, Any]:
    try:
        return read_slot(group)
    except (OSError, RuntimeError, ValueError, TypeError, UnicodeDecodeError) as exc:
        raise CheckpointError(
            f"{group.file.filename}: {group.name} cannot be read ({exc}); the slot is damaged"
        ) from None


def discard_newest(path) -> int:
    """Mark the newest checkpoint slot incomplete, so that resuming uses the previous one.

    For a run whose newest checkpoint is damaged (:class:`CheckpointError` says so). The
    frames after the previous checkpoint are dropped by the resume and recomputed.

    Returns
    -------
    int
        The step the run will resume from.
    """
    path = pathlib.Path(path)
    with open_run(path, "r+") as f:
        slots = complete_slots(f)
        if len(slots) < 2:
            raise CheckpointError(
                f"{path}: holds {len(slots)} complete checkpoint(s); there is no previous one "
                "to fall back to"
            )
        check_state(_read_slot_checked(f[slots[-2][1]]), _n_beads(f), f"{path}: {slots[-2][1]}")
        f[slots[-1][1]].attrs["complete"] = False
        point_link(f, slots[-2][1])
        f.flush()
        return slots[-2][0]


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
    CheckpointError
        When its arrays are damaged (shapes, index ranges, NaN): :func:`usable_slot`.
    """
    path = pathlib.Path(path)
    with open_run(path, "r") as f:
        return usable_slot(f, path)[2]
