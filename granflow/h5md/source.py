"""The one raw reader of H5MD trajectories: frames, contacts, observables, parameters.

:class:`H5MDSource` reads an H5MD file with plain h5py: it finds the particle group
(granflow's ``/particles/beads``, MDAnalysis's ``/particles/trajectory`` or the first
group with a ``position``), validates shapes and ``unit`` attributes once at open, and
then reads one frame at a time in float64 SI units (positions m, velocities m s-1, forces
N, time s), with the ragged contact lists of granflow's ``/contacts`` module decoded here
and nowhere else (:meth:`H5MDSource.read_contacts`). ``granflow.open`` computes fields
from it, the MDAnalysis reader fills its timesteps from it.

The module functions read what needs no particles: :func:`read_observables`,
:func:`read_parameters` and :func:`n_frames`.

A trailing partial frame (a killed run that resized ``value`` but not ``step``) is
ignored: the number of frames is ``len(position/step)``.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import h5py
import numpy as np

from granflow.errors import (
    MissingDataError,
    NonFiniteError,
    NotHDF5Error,
    ShapeMismatchError,
    TrajectoryError,
    TruncatedFileError,
    UnitError,
)

from ._files import attrs_to_dict, guarded, is_granflow, is_live, open_run, open_trajectory
from .layout import (
    CONSTANTS,
    CONTACT_INDEX,
    CONTACT_SCHEMA,
    CONTACTS,
    ELEMENTS,
    FOREIGN_PARTICLE_GROUPS,
    H5MD,
    OBSERVABLE_UNITS,
    OBSERVABLES,
    PARAMETERS,
    PARTICLE_GROUP,
    PARTICLES_ROOT,
    SCENE,
    STEP,
)
from .units import si_factor

#: opens of a live run tried before its error is passed on, and the pause between them [s]
_LIVE_OPEN_TRIES = 8
_LIVE_RETRY_S = 0.05
#: layouts of recently opened files (see H5MDSource._open): the discovery of a file that
#: has not changed since is not done again
_LAYOUT_CACHE_SIZE = 16
_LAYOUTS: OrderedDict[tuple, dict] = OrderedDict()
_LAYOUTS_LOCK = threading.Lock()

__all__ = [
    "H5MDSource",
    "Contacts",
    "Observables",
    "SI_UNITS",
    "read_observables",
    "read_parameters",
    "read_scene",
    "n_frames",
    "is_h5md",
]

#: the units of everything granflow's readers return (MDAnalysis notation)
SI_UNITS = {"time": "s", "length": "m", "velocity": "m/s", "force": "N"}


@dataclass(frozen=True)
class Contacts:
    """The contacts of one frame, in SI units.

    Attributes
    ----------
    frame, step, time : int, int, float
        Frame index, integrator step and time [s].
    pairs : (M, 2) int64
        Bead indices (alpha, beta) of each touching pair, alpha < beta.
    force : (M, 3) float64
        Force ON alpha BY beta [N] (repulsion points along ``branch``).
    branch : (M, 3) float64
        ``x_alpha - x_beta`` [m], minimum image across the periodic axis.
    wall_bead : (K,) int64
        Bead index of each bead-wall contact.
    wall : (K,) int64
        -1 for the drum, k >= 0 for the scene's ``walls[k]``.
    wall_force : (K, 3) float64
        Force ON the bead BY the wall [N].
    wall_branch : (K, 3) float64
        ``x_bead - contact point`` [m].
    """

    frame: int
    step: int
    time: float
    pairs: np.ndarray
    force: np.ndarray
    branch: np.ndarray
    wall_bead: np.ndarray
    wall: np.ndarray
    wall_force: np.ndarray
    wall_branch: np.ndarray

    @property
    def n_pairs(self) -> int:
        return len(self.pairs)

    @property
    def n_wall(self) -> int:
        return len(self.wall_bead)


# record column of the file -> field of Contacts
_CONTACT_FIELDS = {
    ("bead_bead", "pairs"): "pairs",
    ("bead_bead", "force"): "force",
    ("bead_bead", "branch"): "branch",
    ("bead_wall", "bead"): "wall_bead",
    ("bead_wall", "wall"): "wall",
    ("bead_wall", "force"): "wall_force",
    ("bead_wall", "branch"): "wall_branch",
}


@dataclass(frozen=True)
class _RaggedList:
    """One validated contact list: its group, per-frame index and SI factors."""

    group: h5py.Group
    offset: np.ndarray
    count: np.ndarray
    factors: dict


class _TimeSeries:
    """One H5MD time-dependent element: ``step``, ``time``, ``value``.

    ``n_steps`` and ``n_times`` (None without a ``time``) are the lengths of its step and
    time series; ``step`` and ``time`` are read (``time`` in seconds) only for the element
    whose clock is used (``need_time``: the position), None otherwise.
    """

    def __init__(
        self, src: H5MDSource, group: h5py.Group, quantity: str | None, need_time: bool = False
    ):
        self.path = group.name
        self.where = f"{src.filename}: {group.name}"
        for name in ("value", "step"):
            if name not in group:
                raise MissingDataError(
                    f"{src.filename}: {group.name} has no '{name}' dataset; an H5MD "
                    "time-dependent element needs 'step', 'time' and 'value'. Fix: "
                    "rewrite the file with a complete H5MD writer (the file may be damaged)."
                )
        self.value = _member(group, "value")
        steps = _member(group, "step")
        times = _member(group, "time") if "time" in group else None
        # only the position's clock is used (the others are hard links in granflow's
        # files): the other elements' steps and times are checked by their lengths, not
        # read, and a foreign file's unit-less time of another element does not fail
        self.n_steps = _series_length(steps, self.value.shape[0])
        self.n_times = None if times is None else _series_length(times, self.n_steps)
        self.step = self.time = None
        if need_time:
            self.step = _read_step_or_time(steps, self.value.shape[0])
            if times is not None:
                self.time = _read_step_or_time(times, self.n_steps) * src.time_factor(group, times)
        self.factor = (
            src.unit_factor(self.value, quantity, element=self.path.split("/")[-1])
            if quantity is not None
            else 1.0
        )


def _series_length(dset: h5py.Dataset, n: int) -> int:
    """Length of what :func:`_read_step_or_time` reads from ``dset``, without reading it
    (the fixed form, a scalar interval, stands for ``n`` entries)."""
    return n if dset.shape == () else dset.shape[0]


def _read_step_or_time(dset: h5py.Dataset, n: int | None = None) -> np.ndarray:
    """Step/time datasets are (T,) arrays or, in H5MD's fixed form, a scalar interval."""
    if dset.shape == ():
        interval = dset[()]
        offset = dset.attrs.get("offset", 0)
        n = 0 if n is None else n
        return offset + interval * np.arange(n)
    return dset[()]


def _member(group, name: str):
    """``group[name]`` for a file opened read-only, without h5py's per-lookup cost.

    h5py's ``Group.__getitem__`` builds a ``File`` object on every lookup to ask the file's
    mode (~35 of its ~58 us here); the discovery of a file makes ~60 lookups, 90 us each
    on the shared benchmark machine. Trajectories are always opened read-only
    (``open_trajectory``), so a dataset is bound ``readonly=True``, as h5py binds it
    then (shape and reader cached). Missing names raise h5py's KeyError, from the same
    ``h5o.open``; types other than datasets and groups go through h5py.
    """
    oid = h5py.h5o.open(group.id, name.encode())
    kind = h5py.h5i.get_type(oid)
    if kind == h5py.h5i.DATASET:
        return h5py.Dataset(oid, readonly=True)
    if kind == h5py.h5i.GROUP:
        return h5py.Group(oid)
    return group[name]


class H5MDSource:
    """An H5MD trajectory opened for frame-by-frame reading in SI units.

    Parameters
    ----------
    filename : str or os.PathLike
        The H5MD file.
    units : dict, optional
        Override or supply ``unit`` attributes, keyed by element name
        (``{"position": "nm", "time": "ps"}``); for files whose attributes are missing
        or wrong.
    particle_group : str, optional
        Name of the group under ``/particles`` (default: ``beads``, else
        ``trajectory``, else the first group with a ``position`` element).

    Raises
    ------
    TrajectoryError
        (a subclass of it) for a file that is not HDF5, truncated, lacks groups, has
        inconsistent shapes or units without an SI conversion.

    Examples
    --------
    >>> with H5MDSource("run.h5") as src:                        # doctest: +SKIP
    ...     x = src.read_frame(-1)["position"]                    # (N, 3) [m], float64
    ...     c = src.read_contacts(-1)                             # c.pairs, c.force [N]
    """

    def __init__(self, filename, *, units: dict | None = None, particle_group: str | None = None):
        self.filename = os.fspath(filename)
        self._units_override = dict(units or {})
        self._particle_group_name = particle_group
        self.n_frame_reads = 0  # frames read so far (tests count laziness with it)
        # the contact record datasets with their dtype and trailing shape, opened on the
        # first read (h5py's Dataset.dtype builds a new numpy dtype on every call)
        self._record_dsets: dict[tuple, tuple] = {}
        self._open()

    def _open(self):
        # a live run (another process holds the write lock) is read without locking; an
        # open that lands in the middle of the writer's flush sees a half-updated file
        # (3 of 58 opens measured), so such an open is retried a few times
        self.live = is_live(self.filename)
        for attempt in range(_LIVE_OPEN_TRIES if self.live else 1):
            self._file = None
            try:
                key = None if self.live else self._layout_key()
                self._file = open_trajectory(self.filename)
                layout = None
                if key is not None:
                    with _LAYOUTS_LOCK:
                        layout = _LAYOUTS.get(key)
                        if layout is not None:
                            _LAYOUTS.move_to_end(key)
                if layout is not None:
                    self.__dict__.update(_attach(copy.deepcopy(layout), self._file))
                else:
                    self._discover()
                    if key is not None:
                        self._remember_layout(key)
                return
            except TrajectoryError as exc:
                if self._file is not None:
                    self._file.close()
                if attempt + 1 == (_LIVE_OPEN_TRIES if self.live else 1) or isinstance(
                    exc, NotHDF5Error
                ):
                    if self.live:
                        raise type(exc)(
                            f"{exc} (the file is being written by a running process, and "
                            f"{_LIVE_OPEN_TRIES} opens in a row met it mid-flush; try again)"
                        ) from None
                    raise
                time.sleep(_LIVE_RETRY_S)
            except BaseException:
                if self._file is not None:
                    self._file.close()
                raise

    def _layout_key(self) -> tuple | None:
        """What identifies the file's layout: its name, inode, size and modification
        time, and the options of the discovery; None where the file cannot be stat'ed."""
        try:
            st = os.stat(self.filename)
        except OSError:
            return None
        return (
            self.filename,
            st.st_dev,
            st.st_ino,
            st.st_size,
            st.st_mtime_ns,
            repr(sorted(self._units_override.items())),
            self._particle_group_name,
        )

    def _remember_layout(self, key: tuple) -> None:
        """Keep what :meth:`_discover` found (h5py objects as their paths, arrays
        copied), so that opening the unchanged file again skips the discovery: ~80 HDF5
        lookups and the step, time, offset and constant reads, 15-40 ms an open."""
        state = {
            k: v
            for k, v in self.__dict__.items()
            if k not in ("_file", "filename", "live", "n_frame_reads", "_record_dsets")
            and k not in ("_units_override", "_particle_group_name")
        }
        layout = copy.deepcopy(_detach(state))
        with _LAYOUTS_LOCK:
            _LAYOUTS[key] = layout
            _LAYOUTS.move_to_end(key)
            while len(_LAYOUTS) > _LAYOUT_CACHE_SIZE:
                _LAYOUTS.popitem(last=False)

    @guarded("reading its layout")
    def _discover(self):
        f, fn = self._file, self.filename
        if PARTICLES_ROOT not in f:
            raise MissingDataError(
                f"{fn}: no /particles group; this is HDF5 but not an H5MD trajectory "
                f"(top-level groups: {sorted(f.keys())}). Fix: pass an H5MD file (granflow "
                "writes /particles/beads, MDAnalysis /particles/trajectory)."
            )
        root = _member(f, PARTICLES_ROOT)
        groups = list(root)
        name = self._particle_group_name
        if name is None:
            for candidate in (PARTICLE_GROUP, *FOREIGN_PARTICLE_GROUPS, *groups):
                if candidate in root and "position" in _member(root, candidate):
                    name = candidate
                    break
            else:
                raise MissingDataError(
                    f"{fn}: no /particles/<group>/position element (groups: {groups}); "
                    "granflow needs positions. Fix: write positions, or pass "
                    "particle_group= naming the group that has them."
                )
        elif name not in root:
            raise MissingDataError(
                f"{fn}: particle_group={name!r} is not under /particles (groups: {groups})."
                " Fix: pass one of those names."
            )
        g = _member(root, name)
        self.particle_group = name
        self._group = g
        if "position" not in g:
            raise MissingDataError(
                f"{fn}: {g.name} has no 'position' element; granflow needs positions. "
                "Fix: write /particles/<group>/position as an H5MD time series."
            )
        self.elements: dict[str, _TimeSeries] = {}
        for elem, spec in ELEMENTS.items():
            if elem in g:
                self.elements[elem] = _TimeSeries(
                    self, _member(g, elem), spec.quantity, need_time=elem == "position"
                )
        pos = self.elements["position"]
        self.n_frames = len(pos.step)
        if pos.value.ndim != 3 or pos.value.shape[2] != 3:
            raise ShapeMismatchError(
                f"{fn}: {pos.path}/value has shape {pos.value.shape}; expected "
                "(frames, particles, 3). Fix: write positions as (T, N, 3)."
            )
        self.n_atoms = pos.value.shape[1]
        self.time = pos.time
        self.step = np.asarray(pos.step, dtype=np.int64)
        if self.time is None:
            raise MissingDataError(
                f"{fn}: {pos.path} has no 'time' dataset. Fix: write 'time' beside 'step'."
            )
        for elem, ts in self.elements.items():
            self._check_series(ts, (self.n_atoms, 3), elem)
        self.step = self.step[: self.n_frames]
        self.time = np.asarray(self.time[: self.n_frames], dtype=np.float64)
        self._check_clock(pos.path)

        # per-particle constants
        self.radius, self.mass, self.species = (
            self._constant(name, quantity) for name, (_, quantity) in CONSTANTS.items()
        )

        # box
        self.boundary = ("none", "none", "none")
        self.box_edges = None  # (T, 3) or (T, 3, 3) or None, SI
        if "box" in g:
            box = _member(g, "box")
            dim = box.attrs.get("dimension", 3)
            if int(np.asarray(dim)) != 3:
                raise ShapeMismatchError(
                    f"{fn}: {box.name} has dimension = {dim}; granflow reads 3-D boxes only."
                )
            bnd = box.attrs.get("boundary", ["none"] * 3)
            self.boundary = tuple(
                (b.decode() if isinstance(b, bytes) else str(b)).lower() for b in bnd
            )
            if "edges" in box:
                edges = _member(box, "edges")
                if isinstance(edges, h5py.Group):
                    ts = _TimeSeries(self, edges, "length")
                    if ts.n_steps < self.n_frames or ts.value.shape[0] < self.n_frames:
                        raise ShapeMismatchError(
                            f"{fn}: {edges.name}/value has {ts.value.shape[0]} frames but "
                            f"{pos.path}/step has {self.n_frames}. Fix: the file is damaged;"
                            " rewrite the box time series."
                        )
                    self._edges_series = ts
                    self.box_edges = "series"
                else:
                    factor = self.unit_factor(edges, "length", element="edges")
                    self._edges_fixed = np.asarray(edges[()], dtype=np.float64) * factor
                    self.box_edges = "fixed"

        self.parameters = attrs_to_dict(_member(f, PARAMETERS).attrs) if PARAMETERS in f else {}
        self.scene_json = _scene_json(f)
        self.is_granflow = is_granflow(f)
        self._discover_contacts()
        self.observables = {}
        if OBSERVABLES in f:
            observables = _member(f, OBSERVABLES)
            for key in observables:
                item = _member(observables, key)
                if isinstance(item, h5py.Group) and "value" in item:
                    value = _member(item, "value")
                    if value.shape and value.shape[0] >= self.n_frames:
                        self.observables[key] = value

    def _check_clock(self, where: str) -> None:
        """Times finite and non-decreasing, steps increasing: frames are ordered in time."""
        fn = self.filename
        if not np.isfinite(self.time).all():
            t = int(np.flatnonzero(~np.isfinite(self.time))[0])
            raise NonFiniteError(
                f"{fn}: {where}/time[{t}] = {self.time[t]!r}; times must be finite. Fix: "
                f"the file is damaged; read the frames before it (frames=slice(0, {t}))."
            )
        for name, values, ok in (
            ("time", self.time, np.diff(self.time) >= 0),
            ("step", self.step, np.diff(self.step) > 0),
        ):
            if not ok.all():
                t = int(np.flatnonzero(~ok)[0]) + 1
                raise ShapeMismatchError(
                    f"{fn}: {where}/{name}[{t}] = {values[t]!r} is not after {name}[{t - 1}] "
                    f"= {values[t - 1]!r}; frames must be in time order. Fix: the file is "
                    f"damaged; read the frames before it (frames=slice(0, {t}))."
                )

    def _check_series(self, ts: _TimeSeries, tail: tuple, elem: str):
        fn = self.filename
        if ts.value.dtype.kind not in "iuf":
            raise ShapeMismatchError(
                f"{fn}: {ts.path}/value has dtype {ts.value.dtype}; expected real numbers "
                "(float). Fix: the file is damaged or was written by another tool; rewrite "
                f"{elem} as float64."
            )
        if ts.value.ndim != 1 + len(tail) or ts.value.shape[1:] != tail:
            raise ShapeMismatchError(
                f"{fn}: {ts.path}/value has shape {ts.value.shape}, expected (frames, "
                f"{', '.join(map(str, tail))}) to match position (N = {self.n_atoms}). "
                f"Fix: every per-particle time series must hold the same particles."
            )
        lengths = [ts.value.shape[0], ts.n_steps] + ([] if ts.n_times is None else [ts.n_times])
        if min(lengths) < self.n_frames:
            raise ShapeMismatchError(
                f"{fn}: {ts.path} has {min(lengths)} frames but "
                f"/particles/{self.particle_group}/position/step has {self.n_frames}. "
                "Fix: the file is damaged (a writer wrote the step before the value); "
                "rewrite it, or read the first frames with frames=slice(0, n)."
            )

    def _constant(self, name: str, quantity: str | None):
        g = self._group
        if name not in g:
            return None
        d = _member(g, name)
        if isinstance(d, h5py.Group):  # time-dependent constant: take the first frame
            if "value" not in d:
                raise MissingDataError(f"{self.filename}: {d.name} has no 'value' dataset.")
            ds = _member(d, "value")
            arr = ds[0]
        else:
            ds = d
            arr = d[()]
        arr = np.asarray(arr)
        if arr.dtype.kind not in "biuf":
            raise ShapeMismatchError(
                f"{self.filename}: {ds.name} has dtype {arr.dtype}; expected real numbers. "
                "Fix: the file is damaged; rewrite the particle constants."
            )
        if arr.shape != (self.n_atoms,):
            raise ShapeMismatchError(
                f"{self.filename}: {ds.name} has shape {arr.shape}; expected "
                f"({self.n_atoms},), one per particle of {self._group.name}/position. Fix: "
                "write one value per particle."
            )
        if quantity is None:
            return arr.astype(np.int64)
        # the array just read is ours: scaled in place, checked by two reductions (a
        # copy, a product and two boolean temporaries a constant cost ~1 ms an open of
        # the benchmark trajectories, mostly page faults of the new memory). min() is
        # NaN where an entry is, which fails the test as isfinite did
        arr = _scaled(arr, self.unit_factor(ds, quantity, element=name))
        if arr.size and not (_all_finite(arr) and arr.min() > 0):
            bad = int(np.flatnonzero(~np.isfinite(arr) | (arr <= 0))[0])
            raise NonFiniteError(
                f"{self.filename}: {ds.name}[{bad}] = {arr[bad]!r}; every {name} must be "
                "finite and positive. Fix: correct the particle constants."
            )
        return arr

    def _discover_contacts(self):
        f, fn = self._file, self.filename
        self.has_contacts = False
        self.has_wall_contacts = False
        self._ragged: dict[str, _RaggedList] = {}
        if CONTACTS not in f:
            return
        c = _member(f, CONTACTS)
        for kind, records in CONTACT_SCHEMA.items():
            if kind not in c:
                continue
            grp = _member(c, kind)
            for name in (*CONTACT_INDEX, *(rec.name for rec in records)):
                if name not in grp:
                    raise MissingDataError(
                        f"{fn}: {grp.name} has no '{name}' dataset; the ragged contact "
                        "layout of docs/h5md.rst needs offset, count and the record "
                        "arrays. Fix: rewrite the contacts with granflow's writer."
                    )
            offset = np.asarray(_member(grp, "offset")[()], dtype=np.int64)
            count = np.asarray(_member(grp, "count")[()], dtype=np.int64)
            n_c = min(len(offset), len(count))
            if n_c < self.n_frames:
                raise ShapeMismatchError(
                    f"{fn}: {grp.name}/offset and count hold {n_c} frames but "
                    f"{self._group.name}/position/step has {self.n_frames}. Fix: the "
                    "file is damaged; rewrite it, or read only the first frames."
                )
            offset, count = offset[: self.n_frames], count[: self.n_frames]
            rows = None
            dsets = {rec.name: _member(grp, rec.name) for rec in records}
            for rec in records:
                d = dsets[rec.name]
                if d.shape[1:] != rec.trailing:
                    raise ShapeMismatchError(
                        f"{fn}: {d.name} has shape {d.shape}; expected (records, "
                        f"{', '.join(map(str, rec.trailing))})."
                    )
                rows = d.shape[0] if rows is None else min(rows, d.shape[0])
            # offset > rows - count, not offset + count > rows: 2**62 + 2**62 overflows
            bad = (count < 0) | (offset < 0) | (offset > rows - count)
            if bad.any():
                t = int(np.flatnonzero(bad)[0])
                raise ShapeMismatchError(
                    f"{fn}: {grp.name} frame {t} claims records {int(offset[t])}:"
                    f"{int(offset[t]) + int(count[t])} but the record arrays hold {rows} rows. "
                    "Fix: the file is damaged (truncated contact arrays); rewrite it."
                )
            # each frame owns its own rows: overlapping frames would count contacts twice
            if len(offset) > 1:
                overlap = offset[1:] < offset[:-1] + count[:-1]
                if overlap.any():
                    t = int(np.flatnonzero(overlap)[0]) + 1
                    raise ShapeMismatchError(
                        f"{fn}: {grp.name}/offset frame {t} ({offset[t]}) starts inside the "
                        f"records of frame {t - 1} ({offset[t - 1]}:{offset[t - 1] + count[t - 1]}); "
                        "ragged frames must not overlap (docs/h5md.rst). Fix: the file is "
                        "damaged; rewrite it."
                    )
            factors = {
                rec.name: self.unit_factor(
                    dsets[rec.name], rec.quantity, element=f"{kind}/{rec.name}"
                )
                for rec in records
                if rec.quantity is not None
            }
            self._ragged[kind] = _RaggedList(grp, offset, count, factors)
            if kind == "bead_bead":
                self.has_contacts = True
            else:
                self.has_wall_contacts = True

    def unit_factor(self, dset: h5py.Dataset, quantity: str, *, element: str) -> float:
        """SI factor of ``dset`` (a ``value`` or constant dataset) for ``quantity``."""
        where = f"{self.filename}: {dset.name}"
        unit = self._units_override.get(element)
        if unit is None:
            unit = dset.attrs.get("unit")
        if unit is None:
            raise UnitError(
                f"{where} has no 'unit' attribute, so its values cannot be converted to "
                f"SI. Fix: add one (h5py: f[{dset.name!r}].attrs['unit'] = 'm'), or pass "
                f"units={{{element!r}: '<unit>'}} to granflow.open / "
                "granflow.readers.universe."
            )
        if isinstance(unit, np.ndarray):
            unit = unit.item() if unit.shape == () else " ".join(map(str, unit))
        return si_factor(unit, quantity, where=where)

    def time_factor(self, group: h5py.Group, d: h5py.Dataset | None = None) -> float:
        """SI factor of ``group``'s ``time`` dataset (``d``, when it was opened already)."""
        d = _member(group, "time") if d is None else d
        unit = self._units_override.get("time", d.attrs.get("unit"))
        if unit is None:
            raise UnitError(
                f"{self.filename}: {d.name} has no 'unit' attribute, so times cannot be "
                f"converted to seconds. Fix: add one (h5py: f[{d.name!r}].attrs['unit'] "
                "= 's'), or pass units={'time': 's'}."
            )
        return si_factor(unit, "time", where=f"{self.filename}: {d.name}")

    def _frame_index(self, frame) -> int:
        t = int(frame)
        if t < 0:
            t += self.n_frames
        if not 0 <= t < self.n_frames:
            raise IndexError(
                f"{self.filename}: frame {frame} is out of range; the file has "
                f"{self.n_frames} frames."
            )
        return t

    @guarded("reading a frame", index_errors=False)
    def read(self, elem: str, frame: int) -> np.ndarray:
        """One frame of a per-particle element (N, 3) as float64 SI; NaN checked."""
        t = self._frame_index(frame)
        ts = self.elements.get(elem)
        if ts is None:
            raise MissingDataError(
                f"{self.filename}: {self._group.name} has no '{elem}' element "
                f"(elements: {sorted(self.elements)})."
            )
        if self.live:
            self._check_committed(ts.value, t)
        arr = np.asarray(self._h5read(ts.value, t, f"frame {t}"), dtype=np.float64)
        if ts.factor != 1.0:
            arr *= ts.factor
        # every element: NaN forces went on to MDAnalysis unnoticed
        if not _all_finite(arr):
            finite = np.isfinite(arr).all(axis=1)
            if not finite.all():
                bad = np.flatnonzero(~finite)
                raise NonFiniteError(
                    f"{self.filename}: {ts.path}/value frame {t} (step {self.step[t]}) has "
                    f"{len(bad)} particles with NaN or infinite {elem}s (first: particle "
                    f"{bad[0]}). The simulation blew up or the file is damaged. Fix: "
                    f"select frames before it (frames=slice(0, {t})) or rerun with a "
                    "smaller time step."
                )
        return arr

    def _check_committed(self, dset, t: int) -> None:
        """Refuse a frame of a live run whose chunk this handle cannot see.

        HDF5 without SWMR has no consistent concurrent reads: a handle opened earlier may
        hold a stale chunk index, and an unallocated chunk reads as the fill value (all
        zeros, silently: issue 14 row 4). A frame is read only when its chunk is there.
        """
        if not dset.chunks or dset.chunks[0] != 1:
            return
        try:
            info = dset.id.get_chunk_info_by_coord((t,) + (0,) * (dset.ndim - 1))
        except (AttributeError, RuntimeError, ValueError, KeyError, OSError):
            info = None
        if info is None or info.byte_offset is None or not info.size:
            raise TruncatedFileError(
                f"{self.filename}: {dset.name} frame {t} is not readable through this handle "
                "yet: the file is being written by a running process and HDF5 offers no "
                "consistent concurrent reads. Fix: close this Dataset (ds.close()) and open "
                "the file again, or wait for the run to finish."
            )

    def _h5read(self, dset, sel, what: str, out: np.ndarray | None = None):
        """``dset[sel]`` (read into ``out`` if given: the same values), with HDF5's read
        errors (damaged chunks) named and explained."""
        try:
            if out is None:
                return dset[sel]
            dset.read_direct(out, np.s_[sel])
            return out
        except OSError as exc:
            if self.live:
                raise TruncatedFileError(
                    f"{self.filename}: {dset.name} {what} could not be read ({exc}) while "
                    "a running process writes the file (HDF5 offers no consistent "
                    "concurrent reads). Fix: close this Dataset and open the file again, or "
                    "wait for the run to finish."
                ) from None
            raise TruncatedFileError(
                f"{self.filename}: {dset.name} {what} could not be read ({exc}); the file "
                "is damaged there (cut off or overwritten). Fix: copy it again from the "
                "source, or read only the frames before it (frames=slice(0, n))."
            ) from None

    def read_frame(self, frame: int, elements=("position", "velocity")) -> dict:
        """The listed elements of one frame (those present), float64 SI. Counts a read."""
        t = self._frame_index(frame)
        self.n_frame_reads += 1
        return {e: self.read(e, t) for e in elements if e in self.elements}

    def _contact_buffers(self) -> dict:
        """Arrays to read contact records into (:meth:`_read_contacts`), as many rows as
        the fullest frame, in the file's dtype: for a caller that reads many frames and
        is done with each before reading into the same arrays again (granflow.open's
        reader, two sets in turn).

        New arrays cost their page faults on the first write. On the shared 2-core
        benchmark machine 248 000 contact forces read in 2.75 ms (median) into a new
        array and 2.28 ms into one read into before; reading the particles' positions
        and velocities into such arrays as well saved nothing end to end (malloc hands
        back the pages of the frame before).
        """
        out = {}
        for kind, ragged in self._ragged.items():
            rows = int(ragged.count.max()) if len(ragged.count) else 0
            for rec in CONTACT_SCHEMA[kind]:
                dtype = _member(ragged.group, rec.name).dtype
                if rows and (dtype.kind in "iu" if rec.quantity is None else dtype == np.float64):
                    out[kind, rec.name] = np.empty((rows, *rec.trailing), dtype)
        return out

    @guarded("reading the box", index_errors=False)
    def box(self, frame: int):
        """Box edges of ``frame`` (3,) or (3, 3) in metres, or None."""
        t = self._frame_index(frame)
        if self.box_edges == "series":
            s = self._edges_series
            return np.asarray(s.value[t], dtype=np.float64) * s.factor
        if self.box_edges == "fixed":
            return self._edges_fixed
        return None

    def read_contacts(self, frame: int) -> Contacts:
        """The bead-bead and bead-wall contacts of ``frame`` (empty arrays if absent).

        Snapshot ``t`` of a ragged list owns the records ``offset[t]:offset[t] + count[t]``
        (docs/h5md.rst): one contiguous slice, one HDF5 read per column.
        """
        return self._read_contacts(frame, widen=True)

    @guarded("reading the contacts", index_errors=False)
    def _read_contacts(self, frame: int, *, widen: bool, buffers: dict | None = None) -> Contacts:
        """:meth:`read_contacts`; ``widen=False`` keeps integer columns in the file's
        integer dtype (granflow writes int32) instead of int64.

        granflow.open's binning takes the indices as they are (``frame_moments`` widens
        only the first bead of each pair, the one its kernel uses): widening both columns
        of 248 000 pairs here cost ~3 ms a frame, more than the raw read of the contacts.
        The checks are the same either way. ``buffers`` (:meth:`_contact_buffers`): arrays
        to read the records into, where their dtype is the file's (views of them are
        returned).
        """
        t = self._frame_index(frame)
        out = {}
        for kind, records in CONTACT_SCHEMA.items():
            ragged = self._ragged.get(kind)
            if ragged is None:
                for rec in records:
                    key = _CONTACT_FIELDS[kind, rec.name]
                    if rec.quantity is None:
                        out[key] = np.empty((0, *rec.trailing), np.int64)
                    else:
                        out[key] = np.empty((0, *rec.trailing))
                continue
            rows = slice(int(ragged.offset[t]), int(ragged.offset[t] + ragged.count[t]))
            what = f"records of frame {t}"
            physical = []
            for rec in records:
                key = _CONTACT_FIELDS[kind, rec.name]
                known = self._record_dsets.get((kind, rec.name))
                if known is None:
                    d = _member(ragged.group, rec.name)
                    known = self._record_dsets[kind, rec.name] = (d, d.dtype, d.shape[1:])
                dset, dtype, trailing = known
                buf = (buffers or {}).get((kind, rec.name))
                if rows.stop == rows.start:  # what dset[rows] gives, without the HDF5 call
                    raw = np.empty((0, *trailing), dtype)
                elif (
                    buf is None
                    or buf.dtype != dtype
                    or len(buf) < rows.stop - rows.start
                    or (rec.quantity is None and widen)
                ):
                    raw = self._h5read(dset, rows, what)
                else:
                    raw = self._h5read(dset, rows, what, buf[: rows.stop - rows.start])
                if rec.quantity is None:
                    keep = not widen and raw.dtype.kind in "iu"
                    out[key] = raw if keep else np.asarray(raw, dtype=np.int64)
                else:
                    out[key] = _scaled(raw, ragged.factors[rec.name])
                    physical.append((rec.name, key))
            names, keys = zip(*physical)
            self._check_finite(ragged.group, names, out, keys, t)
            beads = out[_CONTACT_FIELDS[kind, records[0].name]]
            if len(beads) and _outside(beads, self.n_atoms):
                raise ShapeMismatchError(
                    f"{self.filename}: {ragged.group.name}/{records[0].name} frame {t} names "
                    f"bead {int(beads.max())} (or a negative index) but there are "
                    f"{self.n_atoms} beads. Fix: the file is damaged."
                )
        return Contacts(frame=t, step=int(self.step[t]), time=float(self.time[t]), **out)

    def _check_finite(self, grp, dsets, out, keys, t):
        for dname, key in zip(dsets, keys):
            if _all_finite(out[key]):
                continue
            ok = np.isfinite(out[key]).all(axis=1)
            if not ok.all():
                bad = np.flatnonzero(~ok)
                raise NonFiniteError(
                    f"{self.filename}: {grp.name}/{dname} frame {t} has {len(bad)} records "
                    f"with NaN or infinite values (first: record {int(bad[0])} of the frame)."
                    " The simulation blew up or the file is damaged. Fix: select frames "
                    f"before it (frames=slice(0, {t}))."
                )

    @property
    def closed(self) -> bool:
        """Whether the file was closed (``close()``, or a Dataset's ``close()``)."""
        return not self._file.id.valid

    def close(self):
        if getattr(self, "_file", None) is not None and self._file.id.valid:
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __getstate__(self):
        # h5py handles do not pickle: reopen (and re-validate) on the other side
        return {
            "filename": self.filename,
            "units": self._units_override,
            "particle_group": self._particle_group_name,
        }

    def __setstate__(self, state):
        self.__init__(
            state["filename"], units=state["units"], particle_group=state["particle_group"]
        )

    def __repr__(self):
        return (
            f"<H5MDSource {self.filename!r}: {self.n_frames} frames, {self.n_atoms} "
            f"particles in /particles/{self.particle_group}>"
        )


@dataclass(frozen=True)
class _H5Path:
    """An HDF5 object of a remembered layout, by its path in the file."""

    name: str


def _detach(obj):
    """``obj`` with its h5py objects replaced by their paths (see _remember_layout)."""
    if isinstance(obj, (h5py.Dataset, h5py.Group)):
        return _H5Path(obj.name)
    if isinstance(obj, dict):
        return {k: _detach(v) for k, v in obj.items()}
    if isinstance(obj, _TimeSeries):
        c = copy.copy(obj)
        c.value = _detach(obj.value)
        return c
    if isinstance(obj, _RaggedList):
        return dataclasses.replace(obj, group=_detach(obj.group))
    return obj


def _attach(obj, f: h5py.File):
    """The inverse of :func:`_detach`: the paths of a layout bound to the open file ``f``."""
    if isinstance(obj, _H5Path):
        return _member(f, obj.name)
    if isinstance(obj, dict):
        return {k: _attach(v, f) for k, v in obj.items()}
    if isinstance(obj, _TimeSeries):
        obj.value = _attach(obj.value, f)
        return obj
    if isinstance(obj, _RaggedList):
        return dataclasses.replace(obj, group=_attach(obj.group, f))
    return obj


def _outside(index: np.ndarray, n: int) -> bool:
    """Whether an integer ``index`` array holds a value below 0 or at least ``n``.

    One pass instead of ``min()`` and ``max()``: viewed as the unsigned integers of
    the same width, a negative index is at least 2**(bits - 1), above any count of
    beads, so the unsigned maximum alone tells (248 000 pairs of int32: ~50 instead of
    ~100 us a frame on the benchmark machine).
    """
    if index.dtype.kind == "i" and 0 <= n <= 2 ** (8 * index.itemsize - 1):
        return int(index.view(f"u{index.itemsize}").max()) >= n
    return bool(index.min() < 0 or index.max() >= n)


def _all_finite(arr: np.ndarray) -> bool:
    """Fast check: a sum is finite iff every term is (barring overflow, then look closer)."""
    with np.errstate(over="ignore", invalid="ignore"):
        if np.isfinite(np.add.reduce(arr, axis=None)):
            return True
    return bool(np.isfinite(arr).all())


def _scaled(arr, factor: float) -> np.ndarray:
    arr = np.asarray(arr, dtype=np.float64)
    if factor != 1.0:
        arr *= factor
    return arr


def _scene_json(f: h5py.File) -> str | None:
    """The scene JSON text of ``/parameters/scene``, or None for a foreign file."""
    if SCENE not in f:
        return None
    raw = _member(f, SCENE)[()]
    return raw.decode() if isinstance(raw, bytes) else str(raw)


@dataclass(frozen=True)
class Observables:
    """The ``/observables`` time series of a trajectory, cut to the committed frames.

    Attributes
    ----------
    time : (T,) float64 or None
        Snapshot times [s] (None when the file stores no ``time``).
    step : (T,) int64 or None
        Integrator steps.
    values : dict of str to ndarray
        Name -> (T,) or (T, k) values, in the units of ``units``.
    units : dict of str to str
        Name -> the dataset's ``unit`` attribute (the layout's unit when it has none).
    """

    time: np.ndarray | None
    step: np.ndarray | None
    values: dict
    units: dict


@guarded("reading the observables")
def read_observables(path) -> Observables:
    """The ``/observables`` series of an H5MD file (no particles needed).

    Parameters
    ----------
    path : str or path-like
        A trajectory written by :func:`granflow.simulate` (or any HDF5 file with
        ``/observables/<name>/{step,time,value}`` groups).

    Returns
    -------
    Observables
        Every series cut to the frames all of them hold (a killed run's partial trailing
        frame is not counted: a series with ``step`` is cut to ``len(step)``).

    Raises
    ------
    MissingDataError
        (a KeyError) When the file has no ``/observables`` group.

    Examples
    --------
    >>> obs = read_observables("run.h5")                          # doctest: +SKIP
    >>> obs.values["head"], obs.units["head"], obs.time           # doctest: +SKIP
    """
    with open_trajectory(path) as f:
        if OBSERVABLES not in f:
            raise MissingDataError(
                f"{os.fspath(path)}: no /observables group; expected the head, shoulder and "
                "centre_of_mass series a granflow.simulate run writes (docs/h5md.rst)"
            )
        values, units = {}, {}
        time = step = None
        for name, group in f[OBSERVABLES].items():
            if not isinstance(group, h5py.Group) or "value" not in group:
                continue
            n = len(group["step"]) if "step" in group else len(group["value"])
            values[name] = np.asarray(group["value"][:n])
            unit = group["value"].attrs.get("unit", OBSERVABLE_UNITS.get(name, ""))
            units[name] = unit.decode() if isinstance(unit, bytes) else str(unit)
            if time is None and "time" in group:
                time = np.asarray(group["time"][:n], dtype=np.float64)
            if step is None and "step" in group:
                step = np.asarray(group["step"][:n], dtype=np.int64)
    n = min((v.shape[0] for v in values.values()), default=0)
    return Observables(
        time=None if time is None else time[:n],
        step=None if step is None else step[:n],
        values={k: v[:n] for k, v in values.items()},
        units=units,
    )


@guarded("reading /parameters")
def read_parameters(path, *, granflow_only: bool = False) -> dict:
    """The ``/parameters`` attributes of a trajectory (empty when it has none).

    Parameters
    ----------
    path : str or path-like
        An H5MD file.
    granflow_only : bool
        Refuse files granflow did not write (:class:`~granflow.errors.TrajectoryFormatError`),
        as resuming a run does.

    Returns
    -------
    dict
        Attribute name -> value (str, number, list or small array), e.g. ``dt`` [s],
        ``drum_rpm``, ``bead_diameter`` [m], ``duration`` [s] of a CLI run.

    Examples
    --------
    >>> read_parameters("run.h5")["dt"]                           # doctest: +SKIP
    """
    opener = open_run if granflow_only else open_trajectory
    with opener(path) as f:
        return attrs_to_dict(f[PARAMETERS].attrs) if PARAMETERS in f else {}


@guarded("reading /parameters/scene")
def read_scene(path) -> str | None:
    """The scene JSON text of ``/parameters/scene``, or None when the file has none.

    granflow's engine stores there the whole scene it ran (``Scene.to_json()``, every
    bead's initial state included); an importer stores its import record. The Datasets of
    :func:`granflow.open` carry only the small ``/parameters`` attributes, so this is how
    the full scene is reached (:func:`granflow.readers.scene` turns it into a ``Scene``).

    Parameters
    ----------
    path : str or path-like
        An H5MD file.

    Returns
    -------
    str or None
        The JSON text; None for a file that stores no scene (another writer's H5MD).

    Examples
    --------
    >>> json.loads(read_scene("run.h5"))["drum"]["rpm"]           # doctest: +SKIP
    35.0
    """
    with open_trajectory(path) as f:
        return _scene_json(f)


@guarded("counting the frames")
def n_frames(path) -> int:
    """Number of complete snapshots in a granflow trajectory: ``len(position/step)``.

    Parameters
    ----------
    path : str or path-like
        A granflow H5MD file.

    Returns
    -------
    int
        Complete frames; a trailing partial frame of a killed run is not counted.

    Raises
    ------
    TrajectoryFormatError
        When the file is not a granflow trajectory.

    Examples
    --------
    >>> n_frames("run.h5")                                        # doctest: +SKIP
    """
    with open_run(path, "r") as f:
        return int(f[STEP].shape[0])


def is_h5md(path) -> bool:
    """Whether ``path`` opens as an HDF5 file with the ``/h5md`` and ``/particles`` groups.

    Never raises: a missing, locked or non-HDF5 file is simply not H5MD.
    """
    try:
        with h5py.File(path, "r") as f:
            return H5MD in f and PARTICLES_ROOT in f
    except (OSError, ValueError):
        return False
