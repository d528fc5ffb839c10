"""``granflow.open(universe)``: continuum fields of any trajectory MDAnalysis reads.

:class:`UniverseSource` offers a :class:`MDAnalysis.Universe` to the field machinery
(:class:`granflow.readers._backend.FieldSource`) with the interface of
:class:`granflow.h5md.H5MDSource`: frames of float64 SI positions and velocities, the
radii, masses, box and ``/parameters``-like scene constants, and, when a LAMMPS contacts
dump is given (``contacts=``), each frame's contact records, parsed by the converter's own
code (:mod:`granflow.readers._dump`, :mod:`granflow.readers.lammps`), so the fields are
those of a converted file::

    u = mda.Universe("atoms.dump", format="LAMMPSDUMP", dt=5e-6,
                     additional_columns=["radius", "f_wall[1]", "f_wall[2]",
                                         "f_wall[3]", "f_wall[4]"])
    ds = granflow.open(u, units="si", drum_radius=0.018,
                       contacts="contacts.dump.gz", preset="lammps")

Units: the rule
---------------
Granflow computes in SI. What a Universe's numbers mean depends on its reader:

* readers that convert to MDAnalysis's base units (XTC, TRR, DCD, NCDF, H5MD, ...: the
  file states its units, or its format fixes them) give Angstrom, ps and Angstrom/ps;
  they are converted to m, s and m/s. Masses are then in u (amu);
* MDAnalysis's ``LAMMPSDUMP`` reader converts nothing: its ``units`` are all None (2.11)
  and it silently ignores ``lengthunit=`` / ``timeunit=``, so a ``units si`` dump reads
  as the numbers in the file, and its times are ``step * dt`` with the ``dt=`` given to
  the Universe (1 "ps" when none was given, with a warning). The dump does not say which
  LAMMPS ``units`` style wrote it, so granflow refuses to guess: pass ``units="si"`` or
  ``"cgs"`` (the run's style; the numbers are then converted exactly, masses included),
  and ``dt=`` to the Universe (or to granflow.open), in the run's units;
* granflow's own reader (:func:`granflow.readers.universe`) is in SI already;
* a Universe in memory (``transfer_to_memory``) has lost its source's units and box
  corner: it is refused unless ``units="mdanalysis"`` (Angstrom, ps) or a LAMMPS style
  says what its numbers are.

``units=`` also names the style of the LAMMPS contacts dumps (always in run units). For a
converting reader, ``units=`` applies to the contacts dumps only. Lengths given to
``granflow.open`` itself (``drum_radius``, ``period``, ``bead_diameter``, ``extent``) are
in metres, as for a file.

MDAnalysis's LAMMPSDUMP reader also moves the box's lower corner to the origin and keeps
no periodicity flags: for such a Universe the dump's headers are scanned once (without
parsing the atoms) and the corner is added back, so a drum centred on the origin stays
there, and ``pp`` along y gives the period. It stores positions and velocities as
float32, so fields agree with those of a converted file to ~1e-7 relative, not 1e-16
(L of a bin whose few beads lie nearly in a plane: to ~1e-3, least squares amplify it).

Speed: the atom side is read by MDAnalysis, which parses a ``LAMMPSDUMP`` line by line in
Python; for large dumps converting first (:func:`granflow.readers.lammps.convert`) is much
faster (``docs/importers.rst``).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from types import SimpleNamespace
from typing import Any

import numpy as np

from granflow.errors import (
    MissingDataError,
    MissingParameterError,
    NonFiniteError,
    UnitError,
)
from granflow.h5md import SI_UNITS, Contacts
from granflow.h5md.units import si_factor

from ._dump import DumpError, scan_boxes

__all__ = ["UniverseSource", "is_universe", "universe_field_source"]

#: readers whose numbers are the run's own (no unit conversion by MDAnalysis)
_RAW_FORMATS = ("LAMMPSDUMP",)
_MDA_BASE = {"length": "Angstrom", "time": "ps"}


def is_universe(obj) -> bool:
    """Whether ``obj`` is an MDAnalysis Universe (without importing MDAnalysis)."""
    return (
        hasattr(obj, "trajectory")
        and hasattr(obj, "atoms")
        and not isinstance(obj, (str, bytes, os.PathLike))
    )


def _reader_units(reader, units, label: str, contacts: bool):
    """(length, time, mass factors to SI, raw, LAMMPS style or None) of a Universe's reader.

    ``raw``: the numbers are the run's own (the reader converts nothing), so the factors
    are those of the style ``units`` names.
    """
    from .lammps import UNITS

    declared = dict(getattr(reader, "units", {}) or {})
    fmt = getattr(reader, "format", type(reader).__name__)
    if isinstance(fmt, (list, tuple)):
        fmt = fmt[0]
    raw = declared.get("length") is None or fmt in _RAW_FORMATS
    style = None
    if units is not None:
        style = str(units).lower()
        if style not in (*UNITS, "mdanalysis"):
            raise UnitError(
                f"{label}: units={units!r} is not supported; granflow knows the LAMMPS unit "
                f"styles {', '.join(repr(u) for u in UNITS)} (exact factors to SI), and "
                "'mdanalysis' (Angstrom and ps). Rerun with 'units si' or 'units cgs', or "
                "convert the trajectory yourself"
            )
    if style == "mdanalysis" and contacts:
        raise UnitError(
            f"{label}: units='mdanalysis' says nothing about the LAMMPS contacts "
            "dumps; give their style, units='si' or 'cgs'"
        )
    if fmt == "MEMORY" and style is None:
        raise UnitError(
            f"{label}: a Universe in memory (transfer_to_memory, MemoryReader) keeps no "
            "record of its source's units: a LAMMPSDUMP's numbers are the run's own, and "
            "its box corner was moved to the origin. Fix: open the original Universe, or "
            "state the units: granflow.open(u, units='mdanalysis') for Angstrom and ps "
            "(or 'si', 'cgs' for a LAMMPS run's own numbers)"
        )
    if style in UNITS and (raw or fmt == "MEMORY"):
        length, mass, time = UNITS[style]
        return length, time, mass, True, style
    if raw and style is None:
        ignored = "; lengthunit= and timeunit= are ignored by it" if fmt == "LAMMPSDUMP" else ""
        raise UnitError(
            f"{label}: MDAnalysis's {fmt} reader does not convert units (its units are "
            f"{declared or 'unset'}{ignored}), and the file does not say which units wrote "
            "it, so granflow does not guess. Fix: granflow.open(u, units='si') (or 'cgs'), "
            "the LAMMPS units style of the run's input script"
        )
    if style in UNITS and not contacts:
        raise UnitError(
            f"{label}: units={units!r}, but MDAnalysis's {fmt} reader converts its numbers "
            f"itself (its units are {declared}), and there is no contacts dump for units= to "
            "apply to. Fix: drop units= (granflow converts from MDAnalysis's Angstrom and ps)"
        )
    style = None if style == "mdanalysis" else style
    if declared == SI_UNITS or (declared.get("length") == "m" and declared.get("time") == "s"):
        return 1.0, 1.0, 1.0, False, style  # granflow's own reader: SI already
    if raw or getattr(reader, "convert_units", True):
        have = dict(_MDA_BASE)
    else:
        have = {"length": declared.get("length"), "time": declared.get("time") or "ps"}
    where = f"{label}: the Universe's"
    return (
        si_factor(have["length"], "length", where=where),
        si_factor(have["time"], "time", where=where),
        si_factor("u", "mass", where=where),
        False,
        style,
    )


class UniverseSource:
    """An MDAnalysis Universe read frame by frame in float64 SI, as an H5MDSource is.

    Parameters are those of :func:`universe_field_source` (see there).
    """

    particle_group = "universe"
    scene_json = None
    is_granflow = False

    def __init__(
        self,
        universe,
        *,
        units: str | None = None,
        dt: float | None = None,
        drum_radius: float | None = None,
        drum_axis: str = "y",
        period: float | None = None,
        bead_diameter: float | None = None,
        contacts=None,
        wall_dump=None,
        contact_columns: Mapping | None = None,
        wall_columns: Mapping | None = None,
        preset: str | None = "lammps",
    ):
        from .lammps import (
            _PERMUTATION,
            PRESETS,
            _check_contact_columns,
            _check_wall_columns,
        )

        self.universe = universe
        reader = universe.trajectory
        fname = getattr(reader, "filename", None)
        self.filename = (
            os.fspath(fname) if isinstance(fname, (str, os.PathLike)) else repr(universe)
        )
        label = self.filename
        self._options = dict(
            units=units,
            dt=dt,
            drum_radius=drum_radius,
            drum_axis=drum_axis,
            period=period,
            bead_diameter=bead_diameter,
            contacts=contacts,
            wall_dump=wall_dump,
            contact_columns=contact_columns,
            wall_columns=wall_columns,
            preset=preset,
        )
        self.n_frame_reads = 0
        self.notes: list[str] = []
        self.length, self.time_u, self.mass_u, self.raw, self.style = _reader_units(
            reader, units, label, contacts is not None or wall_dump is not None
        )
        if drum_axis not in _PERMUTATION:
            raise ValueError(f"{label}: drum_axis={drum_axis!r}; expected 'x', 'y' or 'z'")
        self.perm = list(_PERMUTATION[drum_axis])
        self.n_atoms = len(universe.atoms)
        self.n_frames = len(reader)
        self.elements = {"position": None}

        # times: step * dt for readers that give no times of their own (LAMMPSDUMP)
        kw = getattr(reader, "_kwargs", {}) or {}
        is_dump = getattr(reader, "format", None) == "LAMMPSDUMP" and isinstance(
            fname, (str, os.PathLike)
        )
        headers = scan_boxes(fname) if is_dump else None
        if headers is not None:  # the steps from the headers: no second parse of the atoms
            steps = headers[0][: self.n_frames]
            times = steps * (reader.ts.dt if kw.get("dt") is not None else 1.0)
            if reader[0].has_velocities:
                self.elements["velocity"] = None
        else:
            steps, times = [], []
            for ts in reader:
                steps.append(int(ts.data.get("step", ts.frame)))
                times.append(float(ts.time))
                if ts.has_velocities:
                    self.elements["velocity"] = None
        reader.rewind()
        self.step = np.asarray(steps, np.int64)
        if self.raw and dt is None and kw.get("dt") is None:
            raise MissingParameterError(
                f"{label}: the Universe's reader has no time step (MDAnalysis took dt = 1), "
                "and a dump holds steps, not times. Fix: MDAnalysis.Universe(..., dt=DT) or "
                "granflow.open(u, dt=DT), DT in the run's time unit"
            )
        if dt is not None:
            dt = _positive("dt", dt, label, "the run's time unit")
            if kw.get("dt") is not None and not math.isclose(float(kw["dt"]), dt, rel_tol=1e-12):
                raise ValueError(
                    f"{label}: dt={dt!r} disagrees with the Universe's dt = "
                    f"{kw['dt']!r}; give it once"
                )
            self.time = self.step * dt * self.time_u
            self.dt = dt * self.time_u
        else:
            self.time = np.asarray(times) * self.time_u
            # a dump's dt is the integrator's; other readers' dt is the frame interval
            self.dt = float(kw["dt"]) * self.time_u if self.raw else None

        # box: LAMMPSDUMP loses the lower corner and the pp flags; the headers keep them
        self._origin = None
        self._dump_columns = None
        self.boundary = ("none", "none", "none")
        self._boxes = None
        if headers is not None:
            h_steps, bounds, periodic, columns, row = headers
            if len(h_steps) < self.n_frames:
                raise DumpError(
                    f"{label}: its headers give {len(h_steps)} frames, MDAnalysis "
                    f"{self.n_frames}; the file changed since the Universe was "
                    "made: make it again"
                )
            self._dump_columns = columns
            shift = self._corner_multiple(reader, bounds[0], columns, row, label)
            bounds = bounds[: self.n_frames, self.perm] * self.length
            self._origin = shift * bounds[:, :, 0]
            self._boxes = bounds[:, :, 1] - bounds[:, :, 0]
            per = periodic[0, self.perm]
            self.boundary = tuple("periodic" if p else "none" for p in per)
        elif universe.dimensions is not None:
            self._boxes = None  # read per frame from ts.dimensions

        # per-bead constants
        self.species = None
        self.radius = self._radii(bead_diameter, label)
        self.mass = self._masses()
        self.parameters: dict[str, Any] = {
            "source": f"MDAnalysis {getattr(reader, 'format', '')} Universe",
            "source_files": [self.filename],
        }
        if self.style is not None:
            self.parameters["source_units"] = self.style
        if self.dt is not None:
            self.parameters["dt"] = self.dt
        if drum_radius is not None:
            self.parameters["drum_radius"] = _positive("drum_radius", drum_radius, label, "m")
        if period is not None:
            self.parameters["period"] = _positive("period", period, label, "m")
            self.boundary = (self.boundary[0], "periodic", self.boundary[2])
        elif self.boundary[1] == "periodic":
            self.parameters["period"] = float(self.box(0)[1])
            self.notes.append(
                f"period: the dump's box is periodic along y ('pp'), "
                f"{self.parameters['period']:g} m."
            )
        if self.radius is not None:
            self.parameters["bead_diameter"] = float(np.median(2 * self.radius))
            if self.mass is not None:
                self.parameters["particle_density"] = float(
                    np.median(self.mass / (4.0 / 3.0 * np.pi * self.radius**3))
                )

        self.parameters["import_notes"] = "\n".join(self.notes)

        # contacts: the converter's parsing of the LAMMPS dumps, at this Universe's steps
        self.has_contacts = contacts is not None
        self.has_wall_contacts = False
        self._conv = None
        if contacts is not None or wall_columns is not None or wall_dump is not None:
            if self.style is None:
                raise UnitError(
                    f"{contacts or wall_dump or label}: the contacts dumps are in the run's "
                    "units, and units= was not given. Fix: granflow.open(u, units='si', "
                    "contacts=...) (or 'cgs')"
                )
            if preset is not None and preset not in PRESETS:
                raise ValueError(f"preset={preset!r}; expected one of {sorted(PRESETS)}")
            p = PRESETS.get(preset or "", {})
            cc = contact_columns if contact_columns is not None else p.get("contact_columns")
            if contacts is not None and cc is None:
                raise ValueError(
                    f"{contacts}: contact_columns is needed to read a dump local; "
                    "pass e.g. preset='lammps'"
                )
            pw = p.get("wall_columns", {})
            if wall_columns is None and pw and (wall_dump is not None) == ("id" in pw):
                # as the converter does: the preset's per-atom wall columns when all are there
                need = [] if wall_dump is not None else [pw["flag"], *pw["force"]]
                ts = universe.trajectory[0]
                if all(c in ts.data for c in need):
                    wall_columns = pw
                universe.trajectory.rewind()
            self._setup_contacts(
                None if contacts is None else os.fspath(contacts),
                None if wall_dump is None else os.fspath(wall_dump),
                None if cc is None or contacts is None else _check_contact_columns(cc),
                None
                if wall_columns is None
                else _check_wall_columns(wall_columns, wall_dump is not None),
                label,
            )
        self.closed = False

    def _corner_multiple(self, reader, box0, columns, row, label) -> int:
        """How many box corners MDAnalysis subtracted from the dump's positions (1 or 2).

        MDAnalysis 2.11 moves ``x y z`` by the lower corner ``lo``, but scaled ``xs ys zs``
        by two corners (it scales to ``s L``, already relative to ``lo``, then subtracts
        ``lo`` again). Frame 0's first row, parsed here, tells which this reader did.
        """
        conv = getattr(reader, "lammps_coordinate_convention", "unscaled")
        names = {
            "unscaled": ("x", "y", "z"),
            "scaled": ("xs", "ys", "zs"),
            "unwrapped": ("xu", "yu", "zu"),
            "scaled_unwrapped": ("xsu", "ysu", "zsu"),
        }.get(conv)
        lo, hi = box0[:, 0], box0[:, 1]
        if names is None or "id" not in columns or not row.size or not np.any(lo != 0):
            return 1
        x = row[[columns.index(c) for c in names]]
        if conv.startswith("scaled"):
            x = lo + x * (hi - lo)
        atom = np.flatnonzero(np.asarray(self.universe.atoms.ids) == int(row[columns.index("id")]))
        mda_x = np.asarray(reader[0].positions[atom[0]], np.float64)
        reader.rewind()
        tol = 1e-5 * np.max(hi - lo)  # float32 positions
        for k in (1, 2):
            if np.all(np.abs(mda_x + k * lo - x) <= tol):
                return k
        raise DumpError(
            f"{label}: MDAnalysis's positions of atom {int(row[columns.index('id')])} in frame "
            f"0 ({mda_x.tolist()}) are neither the dump's ({x.tolist()}) minus the box's lower "
            "corner nor minus twice it, so granflow cannot place them. Fix: convert the dump "
            "with granflow.readers.lammps.convert and open the file"
        )

    # ------------------------------------------------------------------ constants
    def _radii(self, bead_diameter, label):
        u = self.universe
        ts = u.trajectory[0]
        r = None
        if hasattr(u.atoms, "radii"):
            r, how = np.asarray(u.atoms.radii, np.float64) * self.length, "the topology's radii"
        elif "radius" in ts.data:
            r, how = (
                np.asarray(ts.data["radius"], np.float64) * self.length,
                "the dump's radius column",
            )
        elif "diameter" in ts.data:
            r, how = (
                0.5 * np.asarray(ts.data["diameter"], np.float64) * self.length,
                "the dump's diameter column",
            )
        u.trajectory.rewind()
        if r is not None:
            if r.shape != (self.n_atoms,) or not (np.isfinite(r).all() and (r > 0).all()):
                raise NonFiniteError(f"{label}: {how} must be finite and positive for every atom")
            self.notes.append(f"radii: from {how}.")
            return r
        if bead_diameter is not None:
            d = _positive("bead_diameter", bead_diameter, label, "m")
            self.notes.append(
                f"radii: the Universe has none; every bead has d = {d:g} m "
                "(bead_diameter), for the packing fraction."
            )
            return np.full(self.n_atoms, d / 2)
        self.notes.append(
            "radii: the Universe has none (no topology radii, no 'radius' in "
            "additional_columns, no bead_diameter), so no packing fraction."
        )
        return None

    def _masses(self):
        attr = getattr(self.universe._topology, "masses", None)
        # MDAnalysis's LAMMPSDUMP parser sets masses of 1.0 without marking them guessed
        # when the dump has no mass column: only the column makes them real
        guessed = (
            getattr(attr, "is_guessed", False)
            if self._dump_columns is None
            else "mass" not in self._dump_columns
        )
        if attr is None or guessed:
            self.notes.append("masses: the Universe's are guessed (or absent), not used.")
            return None
        m = np.asarray(self.universe.atoms.masses, np.float64) * self.mass_u
        if not (np.isfinite(m).all() and (m > 0).all()):
            self.notes.append("masses: the Universe's are not all positive, not used.")
            return None
        return m

    def _setup_contacts(self, contacts, wall_dump, cc, wc, label):
        from .lammps import UNITS, _Conversion, _LocalFrames

        length, mass_u, time_u = UNITS[self.style]
        factors = (length, mass_u, length / time_u, mass_u * length / time_u**2, 1.0 / time_u)
        R = self.parameters.get("drum_radius")
        conv = _Conversion(
            label,
            contacts,
            wall_dump,
            cc,
            wc,
            self.perm,
            factors,
            None,
            R,
            None,
            None,
            math.inf,
            self.style,
            "y",
        )
        ids = np.asarray(self.universe.atoms.ids, np.int64)
        self._id_order = np.argsort(ids, kind="stable")  # sorted-id position -> atom index
        conv.ids, conv.n = ids[self._id_order], self.n_atoms
        if np.any(conv.ids[1:] == conv.ids[:-1]):
            raise DumpError(
                f"{label}: the Universe's atom ids repeat; contacts name atoms "
                "by id, so they must be unique"
            )
        self._conv = conv
        self._cursors = {}
        if contacts is not None:
            self._cursors["pairs"] = contacts
        if wall_dump is not None:
            self._cursors["walls"] = wall_dump
            self.has_wall_contacts = True
        elif wc is not None:
            if R is None and "point" not in wc:
                raise ValueError(
                    f"{label}: wall contacts need their contact points: pass "
                    "drum_radius or map wall_columns['point']"
                )
            cols = [wc["flag"], *wc["force"], *wc.get("point", ())]
            ts = self.universe.trajectory[0]
            missing = [c for c in cols if c not in ts.data]
            self.universe.trajectory.rewind()
            if missing:
                raise MissingDataError(
                    f"{label}: the Universe's timesteps have no {', '.join(map(repr, missing))} "
                    f"(wall_columns); MDAnalysis reads extra dump columns only when asked. Fix: "
                    f"MDAnalysis.Universe(..., additional_columns={cols!r})"
                )
            self._wall_cols = cols
            conv.wall_flag, conv.wall_force = 0, [1, 2, 3]
            conv.wall_point = [4, 5, 6] if "point" in wc else None
            self.has_wall_contacts = True
        self._local: dict[str, Any] = {}
        self._LocalFrames = _LocalFrames

    def _local_frame(self, key: str, t: int):
        """The dump local frame at step ``step[t]``; rewinds when asked for an earlier one."""
        cur = self._local.get(key)
        step = int(self.step[t])
        if cur is None or (cur._frame is not None and cur._frame.step > step):
            if cur is not None:
                cur.reader.close()
            cur = self._local[key] = self._LocalFrames(self._cursors[key])
        frame = cur.at(SimpleNamespace(step=step, index=t), self.filename)
        if frame is None:
            raise DumpError(
                f"{cur.reader.truncated}; the Universe's frame {t} (step {step}) "
                "has no contacts there. Fix: open the frames before it "
                f"(frames=slice(0, {t}))"
            )
        return frame

    # ------------------------------------------------------------------ frames
    def _frame_index(self, frame) -> int:
        t = int(frame)
        if t < 0:
            t += self.n_frames
        if not 0 <= t < self.n_frames:
            raise IndexError(
                f"{self.filename}: frame {frame} is out of range; the Universe "
                f"has {self.n_frames} frames."
            )
        return t

    def _ts(self, t: int):
        # a LAMMPSDUMP seek parses the frame again: reuse the current one (read_frame,
        # then read_contacts of the same frame)
        reader = self.universe.trajectory
        return reader.ts if reader.ts.frame == t else reader[t]

    def read_frame(self, frame: int, elements=("position", "velocity")) -> dict:
        """Positions [m] and velocities [m s-1] of one frame, float64, in atom order."""
        t = self._frame_index(frame)
        self.n_frame_reads += 1
        ts = self._ts(t)
        out = {}
        if "position" in elements:
            x = np.asarray(ts.positions, np.float64)[:, self.perm] * self.length
            if self._origin is not None:
                x += self._origin[t]
            out["position"] = x
        if "velocity" in elements and "velocity" in self.elements:
            out["velocity"] = np.asarray(ts.velocities, np.float64)[:, self.perm] * (
                self.length / self.time_u
            )
        for name, arr in out.items():
            if not np.isfinite(arr).all():
                bad = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
                raise NonFiniteError(
                    f"{self.filename}: frame {t} (step {self.step[t]}) has "
                    f"NaN or infinite {name}s (first: atom {bad}). Fix: "
                    f"open the frames before it (frames=slice(0, {t}))"
                )
        return out

    def box(self, frame: int):
        """Box edge lengths (3,) of ``frame`` [m], or None."""
        t = self._frame_index(frame)
        if self._boxes is not None:
            return self._boxes[t]
        dims = self._ts(t).dimensions
        return None if dims is None else np.asarray(dims[:3], np.float64)[self.perm] * self.length

    def read_contacts(self, frame: int) -> Contacts:
        """The contacts of ``frame`` from the LAMMPS dumps, as in a converted file."""
        t = self._frame_index(frame)
        empty = dict(
            pairs=np.empty((0, 2), np.int64),
            force=np.empty((0, 3)),
            branch=np.empty((0, 3)),
            wall_bead=np.empty(0, np.int64),
            wall=np.empty(0, np.int64),
            wall_force=np.empty((0, 3)),
            wall_branch=np.empty((0, 3)),
        )
        if self._conv is None:
            return Contacts(frame=t, step=int(self.step[t]), time=float(self.time[t]), **empty)
        conv, order = self._conv, self._id_order
        pos = self.read_frame(t, elements=("position",))["position"]
        self.n_frame_reads -= 1  # the positions of the same frame, not a second frame
        spos = pos[order]
        box = self.box(t)
        periodic = np.array([b == "periodic" for b in self.boundary])
        out = dict(empty)
        if "pairs" in self._cursors:
            pairs, force, branch = conv._pair_records(
                self._local_frame("pairs", t), spos, box, periodic
            )
            a, b = order[pairs[:, 0]], order[pairs[:, 1]]
            swap = a > b  # the layout keeps alpha < beta, force on alpha
            a[swap], b[swap] = b[swap], a[swap]
            force[swap] *= -1.0
            branch[swap] *= -1.0
            out.update(pairs=np.stack([a, b], axis=1).astype(np.int64), force=force, branch=branch)
        if "walls" in self._cursors:
            bead, wforce, wbranch = conv._wall_local_records(self._local_frame("walls", t), spos)
        elif self.has_wall_contacts:
            ts = self._ts(t)
            data = np.stack([np.asarray(ts.data[c], np.float64) for c in self._wall_cols], axis=1)[
                order
            ]
            bead, wforce, wbranch = conv._wall_records(SimpleNamespace(index=t), data, spos)
        if self.has_wall_contacts:
            out.update(
                wall_bead=order[bead].astype(np.int64),
                wall=np.full(bead.size, -1, np.int64),
                wall_force=wforce,
                wall_branch=wbranch,
            )
        return Contacts(frame=t, step=int(self.step[t]), time=float(self.time[t]), **out)

    # ------------------------------------------------------------------ lifecycle
    def close(self):
        for cur in getattr(self, "_local", {}).values():
            cur.reader.close()
        self._local = {}

    def __getstate__(self):
        return {"universe": self.universe, "options": self._options}

    def __setstate__(self, state):
        self.__init__(state["universe"], **state["options"])

    def __repr__(self):
        opts = json.dumps(
            {
                k: v if isinstance(v, (str, int, float, type(None))) else repr(v)
                for k, v in self._options.items()
            },
            sort_keys=True,
        )
        return f"<UniverseSource {self.filename!r} {opts}>"


def _positive(name, value, label, unit):
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{label}: {name}={value!r}; expected a positive number ({unit})")
    return v


#: keywords of granflow.open that only a Universe takes
UNIVERSE_OPTIONS = (
    "dt",
    "drum_radius",
    "drum_axis",
    "period",
    "contacts",
    "wall_dump",
    "contact_columns",
    "wall_columns",
    "preset",
)


def universe_field_source(
    universe, *, units=None, bead_diameter=None, particle_group=None, **kwargs
):
    """The :class:`FieldSource` of ``granflow.open(universe, ...)``.

    Parameters
    ----------
    universe : MDAnalysis.Universe
        Any trajectory MDAnalysis reads (positions; velocities for the kinetic fields).
    units : {"si", "cgs", "mdanalysis"}, optional
        The LAMMPS ``units`` style of the numbers granflow reads raw: the contacts dumps,
        and the Universe itself when its reader does not convert units (LAMMPSDUMP;
        required then). ``"mdanalysis"`` states MDAnalysis's Angstrom and ps (for a
        Universe in memory). See the module docstring for the rule.
    bead_diameter : float, optional
        Bead diameter [m], for Universes without radii (every bead then has it, so the
        packing fraction is exact for monodisperse beads).
    dt : float, optional
        Time step in the run's time unit, when the Universe was made without ``dt=``.
    drum_radius : float, optional
        Drum radius [m] (about granflow's y axis through the origin): the bin grid covers
        the drum, and wall contact points are the beads' projections on it.
    drum_axis : {"x", "y", "z"}
        Axis of the drum in the Universe's frame; vectors are permuted to put it on y.
    period : float, optional
        Periodic length along y [m] (default: the box's, when the dump says ``pp``).
    contacts : path, optional
        A LAMMPS ``dump local`` of the pair contacts at the Universe's steps
        (:func:`granflow.readers.lammps.convert`'s ``contacts``).
    wall_dump : path, optional
        A ``dump local`` of the wall contacts (LIGGGHTS ``wall/gran/local``).
    contact_columns, wall_columns : dict, optional
        The mappings of :func:`granflow.readers.lammps.convert` (default: ``preset``'s).
        Per-atom wall columns are read from the Universe's ``ts.data`` (its
        ``additional_columns``).
    preset : {"lammps", "liggghts"} or None
        Default mappings (:data:`granflow.readers.lammps.PRESETS`), default "lammps".
    **kwargs
        The other keywords of :func:`granflow.open` (``bin_size``, ``particle_density``,
        ``frames``, ...).
    """
    from ._backend import FieldSource

    if particle_group is not None:
        raise TypeError(
            "particle_group= selects a group of an H5MD file; select atoms of a "
            "Universe with u.select_atoms(...) before making a new Universe"
        )
    src_kw = {k: kwargs.pop(k) for k in UNIVERSE_OPTIONS if k in kwargs}
    if units is not None and not isinstance(units, str):
        raise TypeError(
            f"units={units!r}: for a Universe, units is the LAMMPS units style "
            "of its raw numbers ('si' or 'cgs'), not a dict of dataset units"
        )
    src = UniverseSource(universe, units=units, bead_diameter=bead_diameter, **src_kw)
    return FieldSource(src.filename, source=src, bead_diameter=bead_diameter, **kwargs)
