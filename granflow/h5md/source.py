"""H5MD trajectories: layout discovery, validation, SI conversion, one-frame reads.

Two layers live here:

* :class:`H5MDSource` reads an H5MD file with plain h5py: it finds the particle group
  (granflow's ``/particles/beads``, MDAnalysis's ``/particles/trajectory`` or the first
  group with a ``position``), validates shapes and ``unit`` attributes once at open,
  and then reads one frame at a time in float64 SI units (positions m, velocities m s-1,
  forces N, time s), with the ragged contact lists of granflow's ``/contacts`` module.
  ``granflow.open`` computes fields from it directly (full precision).
* :class:`GranflowReader`, a subclass of MDAnalysis's
  :class:`~MDAnalysis.coordinates.H5MD.H5MDReader` registered under the format string
  ``"GRANFLOW"``, that fills MDAnalysis timesteps from an :class:`H5MDSource` (so
  MDAnalysis analyses run on granflow files unchanged, in SI units).

A trailing partial frame (a killed run that resized ``value`` but not ``step``) is
ignored: the number of frames is ``len(position/step)``.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass

import h5py
import numpy as np
from MDAnalysis.coordinates import core
from MDAnalysis.coordinates.H5MD import H5MDReader
from MDAnalysis.coordinates.base import ReaderBase
from MDAnalysis.lib.util import store_init_arguments

from ._errors import (
    ConcurrentWriteWarning,
    MissingDataError,
    NonFiniteError,
    NotHDF5Error,
    ShapeMismatchError,
    TrajectoryError,
    TruncatedFileError,
    UnitError,
)
from ._units import si_factor

__all__ = ["H5MDSource", "GranflowReader", "Contacts", "SI_UNITS"]

#: the units of everything granflow's readers return (MDAnalysis notation)
SI_UNITS = {"time": "s", "length": "m", "velocity": "m/s", "force": "N"}

# element -> quantity of its value
_ELEMENTS = {
    "position": "length",
    "velocity": "velocity",
    "force": "force",
    "angular_velocity": "angular_velocity",
}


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


def _open_h5(path: str) -> h5py.File:
    """Open ``path`` read-only, turning h5py's errors into granflow's."""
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


class _TimeSeries:
    """One H5MD time-dependent element: ``step``, ``time``, ``value``."""

    def __init__(self, src: "H5MDSource", group: h5py.Group, quantity: str | None,
                 need_time: bool = False):
        self.path = group.name
        self.where = f"{src.filename}: {group.name}"
        for name in ("value", "step"):
            if name not in group:
                raise MissingDataError(
                    f"{src.filename}: {group.name} has no '{name}' dataset; an H5MD "
                    "time-dependent element needs 'step', 'time' and 'value'. Fix: "
                    "rewrite the file with a complete H5MD writer (the file may be damaged)."
                )
        self.value = group["value"]
        self.step = _read_step_or_time(group["step"], group["value"].shape[0])
        n = len(self.step)
        # only the position's times are used (the others are hard links in granflow's
        # files): do not fail on a foreign file's unit-less time of another element
        if "time" in group:
            raw = _read_step_or_time(group["time"], n)
            self.time = raw * src.time_factor(group) if need_time else raw
        else:
            self.time = None
        self.factor = (
            src.unit_factor(group["value"], quantity, element=group.name.split("/")[-1])
            if quantity is not None
            else 1.0
        )


def _read_step_or_time(dset: h5py.Dataset, n: int | None = None) -> np.ndarray:
    """Step/time datasets are (T,) arrays or, in H5MD's fixed form, a scalar interval."""
    if dset.shape == ():
        interval = dset[()]
        offset = dset.attrs.get("offset", 0)
        n = 0 if n is None else n
        return offset + interval * np.arange(n)
    return dset[()]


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
    """

    def __init__(self, filename, *, units: dict | None = None, particle_group: str | None = None):
        self.filename = os.fspath(filename)
        self._units_override = dict(units or {})
        self._particle_group_name = particle_group
        self.n_frame_reads = 0  # frames read so far (tests count laziness with it)
        self._open()

    # -- opening and validation -------------------------------------------------------
    def _open(self):
        self._file = _open_h5(self.filename)
        try:
            self._discover()
        except BaseException:
            self._file.close()
            raise

    def _discover(self):
        f, fn = self._file, self.filename
        if "particles" not in f:
            raise MissingDataError(
                f"{fn}: no /particles group; this is HDF5 but not an H5MD trajectory "
                f"(top-level groups: {sorted(f.keys())}). Fix: pass an H5MD file (granflow "
                "writes /particles/beads, MDAnalysis /particles/trajectory)."
            )
        groups = list(f["particles"])
        name = self._particle_group_name
        if name is None:
            for candidate in ("beads", "trajectory", *groups):
                if candidate in f["particles"] and "position" in f["particles"][candidate]:
                    name = candidate
                    break
            else:
                raise MissingDataError(
                    f"{fn}: no /particles/<group>/position element (groups: {groups}); "
                    "granflow needs positions. Fix: write positions, or pass "
                    "particle_group= naming the group that has them."
                )
        elif name not in f["particles"]:
            raise MissingDataError(
                f"{fn}: particle_group={name!r} is not under /particles (groups: {groups})."
                " Fix: pass one of those names."
            )
        g = f["particles"][name]
        self.particle_group = name
        self._group = g
        if "position" not in g:
            raise MissingDataError(
                f"{fn}: {g.name} has no 'position' element; granflow needs positions. "
                "Fix: write /particles/<group>/position as an H5MD time series."
            )
        self.elements: dict[str, _TimeSeries] = {}
        for elem, quantity in _ELEMENTS.items():
            if elem in g:
                self.elements[elem] = _TimeSeries(self, g[elem], quantity,
                                                  need_time=elem == "position")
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

        # per-particle constants
        self.radius = self._constant("radius", "length")
        self.mass = self._constant("mass", "mass")
        self.species = self._constant("species", None)

        # box
        self.boundary = ("none", "none", "none")
        self.box_edges = None  # (T, 3) or (T, 3, 3) or None, SI
        if "box" in g:
            box = g["box"]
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
                edges = box["edges"]
                if isinstance(edges, h5py.Group):
                    ts = _TimeSeries(self, edges, "length")
                    if len(ts.step) < self.n_frames or ts.value.shape[0] < self.n_frames:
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

        self.parameters = _attrs_to_dict(f["parameters"].attrs) if "parameters" in f else {}
        if "parameters" in f and "scene" in f["parameters"]:
            raw = f["parameters"]["scene"][()]
            self.scene_json = raw.decode() if isinstance(raw, bytes) else str(raw)
        else:
            self.scene_json = None
        self.is_granflow = "h5md" in f and "modules" in f["h5md"] and "granflow" in f["h5md/modules"]
        self._discover_contacts()
        self.observables = {}
        if "observables" in f:
            for key, item in f["observables"].items():
                if isinstance(item, h5py.Group) and "value" in item:
                    if item["value"].shape and item["value"].shape[0] >= self.n_frames:
                        self.observables[key] = item["value"]

    def _check_series(self, ts: _TimeSeries, tail: tuple, elem: str):
        fn = self.filename
        if ts.value.ndim != 1 + len(tail) or ts.value.shape[1:] != tail:
            raise ShapeMismatchError(
                f"{fn}: {ts.path}/value has shape {ts.value.shape}, expected (frames, "
                f"{', '.join(map(str, tail))}) to match position (N = {self.n_atoms}). "
                f"Fix: every per-particle time series must hold the same particles."
            )
        lengths = [ts.value.shape[0], len(ts.step)] + ([] if ts.time is None else [len(ts.time)])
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
        d = g[name]
        if isinstance(d, h5py.Group):  # time-dependent constant: take the first frame
            if "value" not in d:
                raise MissingDataError(f"{self.filename}: {d.name} has no 'value' dataset.")
            ds = d["value"]
            arr = ds[0]
        else:
            ds = d
            arr = d[()]
        arr = np.asarray(arr)
        if arr.shape != (self.n_atoms,):
            raise ShapeMismatchError(
                f"{self.filename}: {ds.name} has shape {arr.shape}; expected "
                f"({self.n_atoms},), one per particle of {self._group.name}/position. Fix: "
                "write one value per particle."
            )
        if quantity is None:
            return arr.astype(np.int64)
        arr = arr.astype(np.float64) * self.unit_factor(ds, quantity, element=name)
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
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
        if "contacts" not in f:
            return
        c = f["contacts"]
        specs = {
            "bead_bead": (("pairs", (2,)), ("force", (3,)), ("branch", (3,))),
            "bead_wall": (("bead", ()), ("wall", ()), ("force", (3,)), ("branch", (3,))),
        }
        for kind, fields in specs.items():
            if kind not in c:
                continue
            grp = c[kind]
            for name in ("offset", "count") + tuple(n for n, _ in fields):
                if name not in grp:
                    raise MissingDataError(
                        f"{fn}: {grp.name} has no '{name}' dataset; the ragged contact "
                        "layout of docs/h5md.rst needs offset, count and the record "
                        "arrays. Fix: rewrite the contacts with granflow's writer."
                    )
            offset = np.asarray(grp["offset"][()], dtype=np.int64)
            count = np.asarray(grp["count"][()], dtype=np.int64)
            n_c = min(len(offset), len(count))
            if n_c < self.n_frames:
                raise ShapeMismatchError(
                    f"{fn}: {grp.name}/offset and count hold {n_c} frames but "
                    f"{self._group.name}/position/step has {self.n_frames}. Fix: the "
                    "file is damaged; rewrite it, or read only the first frames."
                )
            offset, count = offset[: self.n_frames], count[: self.n_frames]
            rows = None
            for name, tail in fields:
                d = grp[name]
                if d.shape[1:] != tail:
                    raise ShapeMismatchError(
                        f"{fn}: {d.name} has shape {d.shape}; expected (records, "
                        f"{', '.join(map(str, tail))})."
                    )
                rows = d.shape[0] if rows is None else min(rows, d.shape[0])
            end = offset + count
            if np.any(count < 0) or np.any(offset < 0) or (len(end) and end.max() > rows):
                t = int(np.flatnonzero((count < 0) | (offset < 0) | (end > rows))[0])
                raise ShapeMismatchError(
                    f"{fn}: {grp.name} frame {t} claims records {offset[t]}:{end[t]} but "
                    f"the record arrays hold {rows} rows. Fix: the file is damaged "
                    "(truncated contact arrays); rewrite it."
                )
            factors = {
                "force": self.unit_factor(grp["force"], "force", element=f"{kind}/force"),
                "branch": self.unit_factor(grp["branch"], "length", element=f"{kind}/branch"),
            }
            setattr(self, f"_{kind}", (grp, offset, count, factors))
            if kind == "bead_bead":
                self.has_contacts = True
            else:
                self.has_wall_contacts = True

    # -- units --------------------------------------------------------------------------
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

    def time_factor(self, group: h5py.Group) -> float:
        d = group["time"]
        unit = self._units_override.get("time", d.attrs.get("unit"))
        if unit is None:
            raise UnitError(
                f"{self.filename}: {d.name} has no 'unit' attribute, so times cannot be "
                f"converted to seconds. Fix: add one (h5py: f[{d.name!r}].attrs['unit'] "
                "= 's'), or pass units={'time': 's'}."
            )
        return si_factor(unit, "time", where=f"{self.filename}: {d.name}")

    # -- reading ------------------------------------------------------------------------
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

    def read(self, elem: str, frame: int) -> np.ndarray:
        """One frame of a per-particle element (N, 3) as float64 SI; NaN checked."""
        t = self._frame_index(frame)
        ts = self.elements.get(elem)
        if ts is None:
            raise MissingDataError(
                f"{self.filename}: {self._group.name} has no '{elem}' element "
                f"(elements: {sorted(self.elements)})."
            )
        arr = np.asarray(self._h5read(ts.value, t, f"frame {t}"), dtype=np.float64)
        if ts.factor != 1.0:
            arr *= ts.factor
        if elem in ("position", "velocity") and not _all_finite(arr):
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

    def _h5read(self, dset, sel, what: str):
        """``dset[sel]``, with HDF5's read errors (damaged chunks) named and explained."""
        try:
            return dset[sel]
        except OSError as exc:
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
        """The bead-bead and bead-wall contacts of ``frame`` (empty arrays if absent)."""
        t = self._frame_index(frame)
        out = {}
        what = f"records of frame {t}"
        if self.has_contacts:
            grp, offset, count, fac = self._bead_bead
            sl = slice(int(offset[t]), int(offset[t] + count[t]))
            out["pairs"] = np.asarray(self._h5read(grp["pairs"], sl, what), dtype=np.int64)
            out["force"] = _scaled(self._h5read(grp["force"], sl, what), fac["force"])
            out["branch"] = _scaled(self._h5read(grp["branch"], sl, what), fac["branch"])
            self._check_finite(grp, ("force", "branch"), out, ("force", "branch"), t)
            if len(out["pairs"]) and (
                out["pairs"].min() < 0 or out["pairs"].max() >= self.n_atoms
            ):
                raise ShapeMismatchError(
                    f"{self.filename}: /contacts/bead_bead/pairs frame {t} names bead "
                    f"{int(out['pairs'].max())} (or a negative index) but there are "
                    f"{self.n_atoms} beads. Fix: the file is damaged."
                )
        else:
            out["pairs"] = np.empty((0, 2), np.int64)
            out["force"] = np.empty((0, 3))
            out["branch"] = np.empty((0, 3))
        if self.has_wall_contacts:
            grp, offset, count, fac = self._bead_wall
            sl = slice(int(offset[t]), int(offset[t] + count[t]))
            out["wall_bead"] = np.asarray(self._h5read(grp["bead"], sl, what), dtype=np.int64)
            out["wall"] = np.asarray(self._h5read(grp["wall"], sl, what), dtype=np.int64)
            out["wall_force"] = _scaled(self._h5read(grp["force"], sl, what), fac["force"])
            out["wall_branch"] = _scaled(self._h5read(grp["branch"], sl, what), fac["branch"])
            self._check_finite(grp, ("force", "branch"), out, ("wall_force", "wall_branch"), t)
            if len(out["wall_bead"]) and (
                out["wall_bead"].min() < 0 or out["wall_bead"].max() >= self.n_atoms
            ):
                raise ShapeMismatchError(
                    f"{self.filename}: /contacts/bead_wall/bead frame {t} names bead "
                    f"{int(out['wall_bead'].max())} (or a negative index) but there are "
                    f"{self.n_atoms} beads. Fix: the file is damaged."
                )
        else:
            out["wall_bead"] = np.empty(0, np.int64)
            out["wall"] = np.empty(0, np.int64)
            out["wall_force"] = np.empty((0, 3))
            out["wall_branch"] = np.empty((0, 3))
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

    # -- lifetime -----------------------------------------------------------------------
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
        self.__init__(state["filename"], units=state["units"],
                      particle_group=state["particle_group"])

    def __repr__(self):
        return (
            f"<H5MDSource {self.filename!r}: {self.n_frames} frames, {self.n_atoms} "
            f"particles in /particles/{self.particle_group}>"
        )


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


def _attrs_to_dict(attrs) -> dict:
    out = {}
    for key, val in attrs.items():
        if isinstance(val, bytes):
            val = val.decode()
        elif isinstance(val, np.ndarray) and val.dtype.kind in "SO":
            val = [v.decode() if isinstance(v, bytes) else v for v in val.tolist()]
        elif isinstance(val, np.generic):
            val = val.item()
        out[key] = val
    return out


class GranflowReader(H5MDReader):
    """MDAnalysis reader for granflow's H5MD trajectories (and other H5MD files), in SI.

    Registered with MDAnalysis as ``format="GRANFLOW"``; use it through
    :func:`granflow.readers.universe` or
    ``MDAnalysis.Universe(path, format="GRANFLOW", topology_format="GRANFLOW")``.

    Differences from the stock :class:`~MDAnalysis.coordinates.H5MD.H5MDReader`:
    SI units are accepted (and any H5MD unit is converted to SI: lengths in m, time in s,
    velocities in m s-1, forces in N; ``reader.units`` says so), the particle group is
    granflow's ``beads`` (or ``trajectory``, or the first group with positions), a
    trailing partial frame is ignored, each frame's contacts are in
    ``ts.data["contacts"]`` (a :class:`Contacts`) when the file has them, and angular
    velocities [rad s-1] in ``ts.data["angular_velocity"]`` (float64, (N, 3)).

    Box: a granflow drum is periodic along y only, but MDAnalysis knows only fully
    periodic or open boxes. For a mixed boundary, ``ts.dimensions`` holds the periodic
    y length and, along the open axes, twice the particles' extent plus one: then
    MDAnalysis's minimum image never wraps across an open axis, and distances across
    the periodic seam are right.

    Parameters
    ----------
    filename : str
        The H5MD file.
    contacts : bool
        Read each frame's contacts into ``ts.data["contacts"]`` (default True).
    units : dict, optional
        Unit overrides per element, see :class:`H5MDSource`.
    particle_group : str, optional
        Group under ``/particles`` to read.
    """

    format = "GRANFLOW"
    units = dict(SI_UNITS)

    @store_init_arguments
    def __init__(self, filename, convert_units=True, *, contacts: bool = True,
                 units: dict | None = None, particle_group: str | None = None, **kwargs):
        # skip H5MDReader.__init__: its unit table refuses metres and it would open the
        # file a second time; keep ReaderBase's bookkeeping.
        ReaderBase.__init__(self, filename, convert_units=convert_units, **kwargs)
        self.filename = os.fspath(filename)
        self._read_contacts = contacts
        self._driver = None
        self._comm = None
        self._source_kwargs = {"units": units, "particle_group": particle_group}
        self.open_trajectory()
        src = self._source
        if src.n_frames == 0:
            src.close()
            raise TrajectoryError(
                f"{self.filename}: /particles/{src.particle_group}/position has no complete "
                "frame (a run killed before its first snapshot). Fix: rerun it, or resume "
                "it (granflow simulate --resume) if it has a checkpoint."
            )
        self.n_atoms = src.n_atoms
        self._has = {name: name in src.elements for name in ("position", "velocity", "force")}
        self.units = dict(SI_UNITS)
        self.compression = src.elements["position"].value.compression
        self.compression_opts = src.elements["position"].value.compression_opts
        self.ts = self._Timestep(
            self.n_atoms,
            positions=self.has_positions,
            velocities=self.has_velocities,
            forces=self.has_forces,
            **self._ts_kwargs,
        )
        if len(src.time) >= 2 and "dt" not in self.ts.data:
            self.ts.data["dt"] = float(src.time[1] - src.time[0])  # [s]
        self._read_next_timestep()

    @staticmethod
    def _format_hint(thing):
        return False  # chosen explicitly by format="GRANFLOW"

    @staticmethod
    def parse_n_atoms(filename, **kwargs):
        with H5MDSource(filename) as src:
            return src.n_atoms

    def open_trajectory(self):
        self._frame = -1
        self._source = H5MDSource(self.filename, **self._source_kwargs)
        self._file = self._source._file
        self._particle_group = self._source._group

    @property
    def source(self) -> H5MDSource:
        """The underlying :class:`H5MDSource` (float64 SI reads, contacts)."""
        return self._source

    @property
    def n_frames(self):
        return self._source.n_frames

    def _read_frame(self, frame):
        src = self._source
        if not 0 <= frame < src.n_frames:
            raise IOError(f"frame {frame} out of range ({src.n_frames} frames)")
        self._frame = frame
        ts = self.ts
        ts.frame = frame
        ts.time = float(src.time[frame])
        ts.data["step"] = int(src.step[frame])
        for key, dset in src.observables.items():
            ts.data[key] = dset[frame]
        data = src.read_frame(
            frame, elements=[e for e in ("position", "velocity", "force") if self._has[e]]
        )
        if self._has["position"]:
            ts.positions[:] = data["position"]
        if self._has["velocity"]:
            ts.velocities[:] = data["velocity"]
        if self._has["force"]:
            ts.forces[:] = data["force"]
        if "angular_velocity" in src.elements:  # MDAnalysis has no slot for it
            ts.data["angular_velocity"] = src.read("angular_velocity", frame)
        ts.dimensions = self._dimensions(frame, data.get("position"))
        if self._read_contacts and (src.has_contacts or src.has_wall_contacts):
            ts.data["contacts"] = src.read_contacts(frame)
        return ts

    def _dimensions(self, frame, position):
        src = self._source
        edges = src.box(frame)
        periodic = [b == "periodic" for b in src.boundary]
        if edges is None or not any(periodic):
            return None
        if edges.shape == (3, 3):
            if all(periodic):
                return core.triclinic_box(*edges)
            edges = np.diag(edges).copy()
        if all(periodic):
            return [*edges, 90.0, 90.0, 90.0]
        lengths = np.array(edges, dtype=np.float64)
        ptp = np.ptp(position, axis=0) if position is not None and len(position) else lengths
        for k in range(3):
            if not periodic[k]:
                lengths[k] = 2.0 * max(ptp[k], lengths[k]) + 1.0
        return [*lengths, 90.0, 90.0, 90.0]

    def _get_dt(self):
        """Time between the first two frames [s] (MDAnalysis asks for it)."""
        t = self._source.time
        if len(t) < 2:
            raise AttributeError("dt is undefined for a one-frame trajectory")
        return float(t[1] - t[0])

    def _copy_to_data(self):  # pragma: no cover - superseded by _read_frame
        pass

    def _convert_units(self):  # values are SI already
        pass

    def _reopen(self):
        self.close()
        self.open_trajectory()

    def close(self):
        if getattr(self, "_source", None) is not None:
            self._source.close()

    def __getstate__(self):
        state = self.__dict__.copy()
        for key in ("_particle_group", "_file", "_source"):
            state.pop(key, None)
        return state

    def __setstate__(self, state):
        self.__dict__ = state
        frame = self._frame
        self.open_trajectory()
        self._frame = frame
