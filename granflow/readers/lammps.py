"""Convert LAMMPS (GRANULAR) dumps into granflow's H5MD layout, with their contacts.

Most granular simulations are run with LAMMPS, not granflow's engine. :func:`convert`
turns a run's text dumps into the layout of ``docs/h5md.rst``, so that
:func:`granflow.open` gives its continuum fields, contact stress, μ and I included::

    import granflow as gf
    from granflow.readers import lammps

    lammps.convert("atoms.dump", "run.h5", contacts="contacts.dump.gz", dt=5e-6,
                   contact_columns={"id1": "c_pid[1]", "id2": "c_pid[2]",
                                    "normal_force": ("c_pl[2]", "c_pl[3]", "c_pl[4]"),
                                    "tangential_force": ("c_pl[5]", "c_pl[6]", "c_pl[7]")},
                   wall_columns={"flag": "f_wall[1]",
                                 "force": ("f_wall[2]", "f_wall[3]", "f_wall[4]")},
                   drum_radius=0.018, gravity=9.81)
    ds = gf.open("run.h5")

Inputs (the LAMMPS lines a user adds are in ``docs/importers.rst``):

* the atoms: a ``dump custom`` text file, plain or ``.gz``, with ``id``, ``radius`` or
  ``diameter``, positions (``x y z``, unwrapped ``xu yu zu`` or scaled ``xs ys zs``),
  velocities ``vx vy vz``, ``mass`` (or ``particle_density=``), and optionally
  ``fx fy fz`` and ``omegax omegay omegaz``; any column order, ids in any order;
* the pair contacts: a ``dump local`` file of ``compute property/local patom1 patom2``
  and ``compute pair/local ... fx fy fz p1 p2 p3`` (for gran styles ``fx fy fz`` is the
  normal force on atom 1 and ``p1..p3`` the tangential force on atom 1); a dump does not
  say what its ``c_...[k]`` columns mean, so ``contact_columns`` names them. Entries with
  zero force (pairs within the neighbour cutoff that do not touch; ``cutoff radius``
  drops them in LAMMPS already) are skipped;
* the wall contacts: per-atom columns of ``fix wall/gran/region ... contacts`` in the
  atoms dump (``wall_columns``: ``flag``, ``force`` and optionally ``point``, the contact
  point columns 5-7); without ``point`` the contact point is the bead centre's projection
  on the drum of ``drum_radius`` about ``drum_axis`` through the origin.

What is computed:

* everything is converted to SI (``units="si"`` or ``"cgs"``, exactly); the scalars
  given by the caller (``dt``, ``drum_radius``, ``gravity``, ``particle_density``) are in
  the run's units, as in its input script;
* ``time = step * dt``; branch vectors ``x_alpha - x_beta`` from the positions, with the
  minimum image across periodic axes; pairs are stored once, ``alpha < beta``, sorted;
* granflow's per-bead force is the sum of the contact forces. LAMMPS's ``fx fy fz``
  include ``fix gravity``, so ``m g`` is subtracted when ``gravity`` is given; otherwise
  the dumped force is stored as it is and ``/parameters`` ``force_includes_gravity`` says so;
* **the force balance of every frame**: per bead, pair records + wall records + m g
  against the dumped force. ``pair/local`` re-evaluates the forces after the step with
  end-of-step velocities, so the balance closes to round-off only on a frame written at
  a run's set-up step (the first frame of a ``run``); later frames differ by O(dt) in
  the damping terms (0.04 to 0.26 of the median contact force on the fixture drum). The
  residual of each frame is stored as the observables ``force_balance_residual`` [N]
  (largest over beads) and ``force_balance_relative`` (that over the median contact
  force), summarised in ``/parameters`` ``import_notes``, and a
  :class:`ForceBalanceWarning` is issued when a frame exceeds ``balance_tolerance``
  (a wrong column mapping gives O(1)).

The file is written under a temporary name beside ``output`` and renamed at the end, so a
failed conversion leaves nothing behind. Memory is one frame of each dump.

Measured on the fixture drum (174 beads, ``%.13g`` dumps, LAMMPS 29 Sep 2021): the set-up
frame balances to 1.9e-11 of the median contact force (si; 2.4e-11 cgs), later frames to
4e-2 and 2.6e-1. The whole conversion runs at 35-54 MB/s of dump text on 7k-bead frames, the
parser alone at 0.91-0.95x ``pandas.read_csv`` (``docs/importers.rst``,
``benchmarks/bench_convert.py``).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from granflow.errors import GranflowWarning, MissingDataError, UnitError

from ._dump import DumpError, DumpFrame, DumpReader, require_columns

__all__ = ["convert", "UNITS", "DumpError", "ForceBalanceWarning", "PRESETS"]


class ForceBalanceWarning(GranflowWarning):
    """A converted frame's per-bead forces do not balance its contact records."""


#: run units -> factors to SI of (length m, mass kg, time s); LAMMPS ``units`` styles
UNITS: dict[str, tuple[float, float, float]] = {
    "si": (1.0, 1.0, 1.0),
    "cgs": (1e-2, 1e-3, 1.0),
}

#: column mappings of the common recipes (``preset=``)
PRESETS: dict[str, dict[str, Any]] = {
    "lammps": {
        "contact_columns": {
            "id1": "c_pid[1]",
            "id2": "c_pid[2]",
            "normal_force": ("c_pl[2]", "c_pl[3]", "c_pl[4]"),
            "tangential_force": ("c_pl[5]", "c_pl[6]", "c_pl[7]"),
        },
        "wall_columns": {"flag": "f_wall[1]", "force": ("f_wall[2]", "f_wall[3]", "f_wall[4]")},
    },
    # LIGGGHTS: compute pgl all pair/gran/local pos id force -> x1(3) x2(3) id1 id2 periodic
    # f(3), the force on id1; compute wgl all wall/gran/local pos id force -> contact
    # point(3) x(3) mesh triangle id f(3), the force on the atom (a second dump local)
    "liggghts": {
        "contact_columns": {
            "id1": "c_pgl[7]",
            "id2": "c_pgl[8]",
            "force": ("c_pgl[10]", "c_pgl[11]", "c_pgl[12]"),
        },
        "wall_columns": {
            "id": "c_wgl[9]",
            "force": ("c_wgl[10]", "c_wgl[11]", "c_wgl[12]"),
            "point": ("c_wgl[1]", "c_wgl[2]", "c_wgl[3]"),
        },
    },
}

_AXES = {"x": 0, "y": 1, "z": 2}
# cyclic permutations (proper rotations) that bring the drum axis onto granflow's y
_PERMUTATION = {"y": (0, 1, 2), "x": (2, 0, 1), "z": (1, 2, 0)}
_POSITIONS = (("x", "y", "z"), ("xu", "yu", "zu"), ("xs", "ys", "zs"), ("xsu", "ysu", "zsu"))


def _vector_columns(mapping: Mapping[str, Any], key: str, where: str) -> tuple[str, str, str]:
    cols = mapping[key]
    if isinstance(cols, str) or len(cols) != 3:
        raise ValueError(
            f"{where}[{key!r}] = {cols!r}; expected three column names (x, y, z), e.g. "
            "('c_pl[2]', 'c_pl[3]', 'c_pl[4]')"
        )
    return tuple(str(c) for c in cols)


def _check_contact_columns(cc: Mapping[str, Any]) -> dict[str, Any]:
    if not isinstance(cc, Mapping) or "id1" not in cc or "id2" not in cc:
        raise ValueError(
            f"contact_columns={cc!r}; expected a dict with 'id1', 'id2' and either 'force' or "
            "'normal_force' and 'tangential_force', e.g. {'id1': 'c_pid[1]', 'id2': "
            "'c_pid[2]', 'normal_force': ('c_pl[2]', 'c_pl[3]', 'c_pl[4]'), "
            "'tangential_force': ('c_pl[5]', 'c_pl[6]', 'c_pl[7]')}"
        )
    out = {"id1": str(cc["id1"]), "id2": str(cc["id2"])}
    if "force" in cc:
        if "normal_force" in cc or "tangential_force" in cc:
            raise ValueError(
                "contact_columns: give 'force' or 'normal_force' + 'tangential_force', not both"
            )
        out["force"] = [_vector_columns(cc, "force", "contact_columns")]
    elif "normal_force" in cc:
        out["force"] = [_vector_columns(cc, "normal_force", "contact_columns")]
        if "tangential_force" in cc:
            out["force"].append(_vector_columns(cc, "tangential_force", "contact_columns"))
    else:
        raise ValueError(
            "contact_columns has no 'force' nor 'normal_force'; name the columns of the "
            "force on atom id1, e.g. 'force': ('c_pl[2]', 'c_pl[3]', 'c_pl[4]')"
        )
    unknown = set(cc) - {"id1", "id2", "force", "normal_force", "tangential_force"}
    if unknown:
        raise ValueError(
            f"contact_columns: unknown key(s) {sorted(unknown)}; expected id1, "
            "id2, force or normal_force and tangential_force"
        )
    return out


def _check_wall_columns(wc: Mapping[str, Any], local: bool) -> dict[str, Any]:
    if local:
        # a dump local of wall contacts (LIGGGHTS wall/gran/local): one row per contact
        if not isinstance(wc, Mapping) or "id" not in wc or "force" not in wc:
            raise ValueError(
                f"wall_columns={wc!r}; a wall_contacts dump local needs 'id' (the atom id), "
                "'force' and optionally 'point', e.g. {'id': 'c_wgl[9]', 'force': "
                "('c_wgl[10]', 'c_wgl[11]', 'c_wgl[12]'), 'point': ('c_wgl[1]', 'c_wgl[2]', "
                "'c_wgl[3]')}"
            )
        out = {"id": str(wc["id"]), "force": _vector_columns(wc, "force", "wall_columns")}
        if "point" in wc:
            out["point"] = _vector_columns(wc, "point", "wall_columns")
        unknown = set(wc) - {"id", "force", "point"}
        if unknown:
            raise ValueError(
                f"wall_columns: unknown key(s) {sorted(unknown)}; a wall_contacts "
                "dump takes id, force and optionally point"
            )
        return out
    if not isinstance(wc, Mapping) or "flag" not in wc or "force" not in wc:
        raise ValueError(
            f"wall_columns={wc!r}; expected a dict with 'flag' and 'force' (and optionally "
            "'point'), e.g. {'flag': 'f_wall[1]', 'force': ('f_wall[2]', 'f_wall[3]', "
            "'f_wall[4]')}"
        )
    out = {"flag": str(wc["flag"]), "force": _vector_columns(wc, "force", "wall_columns")}
    if "point" in wc:
        out["point"] = _vector_columns(wc, "point", "wall_columns")
    unknown = set(wc) - {"flag", "force", "point"}
    if unknown:
        raise ValueError(
            f"wall_columns: unknown key(s) {sorted(unknown)}; expected flag, "
            "force and optionally point"
        )
    return out


def _gravity_vector(gravity, acc: float) -> np.ndarray | None:
    if gravity is None:
        return None
    g = np.asarray(gravity, dtype=np.float64)
    if g.ndim == 0:
        # ``fix gravity g vector 0 0 -1``, the usual drum set-up
        g = np.array([0.0, 0.0, -float(g)])
    if g.shape != (3,) or not np.isfinite(g).all():
        raise ValueError(
            f"gravity={gravity!r}; expected the acceleration as a number g "
            "(meaning (0, 0, -g)) or a vector (gx, gy, gz), in the run's units"
        )
    return g * acc


def _optional(columns: tuple[str, ...], names: tuple[str, ...]) -> list[int] | None:
    """Indices of ``names`` when all are among ``columns``, else None."""
    return [columns.index(c) for c in names] if all(c in columns for c in names) else None


def _positive(name: str, value, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise ValueError(
            f"{name}={value!r}; expected a positive number ({unit}, in the run's units)"
        )
    return v


def convert(
    atoms: str | os.PathLike,
    output: str | os.PathLike,
    *,
    contacts: str | os.PathLike | None = None,
    wall_contacts: str | os.PathLike | None = None,
    dt: float,
    units: str = "si",
    contact_columns: Mapping[str, Any] | None = None,
    wall_columns: Mapping[str, Any] | None = None,
    drum_radius: float | None = None,
    drum_axis: str = "y",
    gravity=None,
    particle_density: float | None = None,
    overwrite: bool = False,
    preset: str | None = None,
    balance_tolerance: float = 0.5,
    progress: bool | None = None,
) -> str:
    """Convert a LAMMPS ``dump custom`` (and its contact dumps) to a granflow H5MD file.

    Parameters
    ----------
    atoms : str or path-like
        ``dump custom`` text file (``.gz`` read as gzip): ``id``, ``radius`` or
        ``diameter``, positions, ``vx vy vz``; ``mass``, ``fx fy fz``, ``omegax omegay
        omegaz`` and the wall columns are read when present.
    output : str or path-like
        The H5MD file to write.
    contacts : str or path-like, optional
        ``dump local`` file of the pair contacts, frames at the steps of ``atoms``.
    wall_contacts : str or path-like, optional
        ``dump local`` file of the wall contacts, one row each (LIGGGHTS's
        ``compute wall/gran/local``); ``wall_columns`` then names ``id``, ``force`` and
        optionally ``point`` of that file.
    dt : float
        The run's time step (run units of time); ``time = step * dt``.
    units : {"si", "cgs"}
        The run's LAMMPS ``units`` style.
    contact_columns : dict, optional
        Names of the contact dump's columns: ``id1``, ``id2`` and ``force`` or
        ``normal_force`` + ``tangential_force`` (three names each; force on atom id1 by
        atom id2). Default: the ``preset``'s, for the recipe of ``docs/importers.rst``.
    wall_columns : dict, optional
        Columns of ``fix wall/gran/region ... contacts`` in the atoms dump: ``flag``,
        ``force`` (on the bead) and optionally ``point`` (contact point). None: no wall
        contacts (unless the preset's columns are all in the dump).
    drum_radius : float, optional
        Radius of the drum (run units of length); stored in ``/parameters`` and used for
        contact points when ``wall_columns`` has no ``point``.
    drum_axis : {"x", "y", "z"}
        Axis of the drum, through the origin. granflow's layout has the drum along y: for
        "x" or "z" every vector is cyclically permuted (a rotation) to put it there.
    gravity : float or array_like (3,), optional
        The run's ``fix gravity`` acceleration (run units): a number g means (0, 0, -g).
        When given, m g is subtracted from the dumped forces.
    particle_density : float, optional
        Bead material density (run units), for dumps without ``mass``.
    overwrite : bool
        Replace ``output`` if it exists.
    preset : {"lammps", "liggghts"}, optional
        Default column mappings (:data:`PRESETS`) of the recipes of ``docs/importers.rst``.
    balance_tolerance : float
        Largest per-bead force-balance residual, relative to the median contact force,
        before a :class:`ForceBalanceWarning` (default 0.5: frames after a set-up step reach
        0.26 on the fixture drum, a wrong mapping several).
    progress : bool, optional
        Show a progress bar (default: when stderr is a terminal).

    Returns
    -------
    str
        The path written.

    Raises
    ------
    DumpError
        Malformed dumps, atom ids missing from a frame, contacts naming unknown ids, steps
        going backwards (each message names the file, the frame and the fix).
    MissingDataError
        A required or mapped column is absent.
    UnitError
        ``units`` other than "si" and "cgs".

    Examples
    --------
    >>> from granflow.readers import lammps
    >>> lammps.convert("atoms.dump", "run.h5", dt=5e-6, gravity=9.81,   # doctest: +SKIP
    ...                drum_radius=0.018, contacts="contacts.dump",
    ...                preset="lammps")
    'run.h5'
    """
    from granflow.h5md import TrajectoryWriter

    atoms, output = os.fspath(atoms), os.fspath(output)
    contacts = None if contacts is None else os.fspath(contacts)
    wall_contacts = None if wall_contacts is None else os.fspath(wall_contacts)
    key = str(units).lower()
    if key not in UNITS:
        raise UnitError(
            f"{atoms}: units={units!r} is not supported; the converter knows the LAMMPS unit "
            f"styles {', '.join(repr(u) for u in UNITS)} (exact factors to SI). Rerun LAMMPS "
            "with 'units si' or 'units cgs', or convert the dump's columns yourself"
        )
    length, mass_u, time_u = UNITS[key]
    velocity_u, force_u = length / time_u, mass_u * length / time_u**2
    dt = _positive("dt", dt, "time step") * time_u
    if drum_axis not in _PERMUTATION:
        raise ValueError(f"drum_axis={drum_axis!r}; expected 'x', 'y' or 'z'")
    perm = list(_PERMUTATION[drum_axis])
    R = None if drum_radius is None else _positive("drum_radius", drum_radius, "length") * length
    g_run = _gravity_vector(gravity, length / time_u**2)
    g = None if g_run is None else g_run[perm]
    rho_given = (
        None
        if particle_density is None
        else _positive("particle_density", particle_density, "density") * mass_u / length**3
    )
    if preset is not None:
        if preset not in PRESETS:
            raise ValueError(f"preset={preset!r}; expected one of {sorted(PRESETS)}")
        if contact_columns is None and contacts is not None:
            contact_columns = PRESETS[preset]["contact_columns"]
        preset_wall = PRESETS[preset]["wall_columns"]
        if wall_columns is None and (wall_contacts is not None) == ("id" in preset_wall):
            wall_columns = preset_wall
    if contacts is not None and contact_columns is None:
        raise ValueError(
            f"{contacts}: contact_columns is needed to read a dump local (its c_...[k] "
            "columns do not say what they hold); pass e.g. preset='lammps' or "
            "contact_columns={'id1': 'c_pid[1]', 'id2': 'c_pid[2]', 'force': (...)}"
        )
    cc = None if contact_columns is None else _check_contact_columns(contact_columns)
    if wall_contacts is not None and wall_columns is None:
        raise ValueError(
            f"{wall_contacts}: wall_columns is needed to read a wall contacts dump "
            "local; pass e.g. preset='liggghts' or wall_columns={'id': ..., "
            "'force': (...), 'point': (...)}"
        )
    wc = (
        None
        if wall_columns is None
        else _check_wall_columns(wall_columns, wall_contacts is not None)
    )
    if os.path.exists(output) and not overwrite:
        raise FileExistsError(
            f"{output}: file already exists; pass overwrite=True "
            "(--overwrite) to replace it, or choose another output path"
        )
    for path in (atoms, contacts, wall_contacts):
        if path is not None and not os.path.isfile(path):
            raise FileNotFoundError(f"{path}: no such dump file")

    directory = os.path.dirname(os.path.abspath(output))
    fd, tmp = tempfile.mkstemp(
        prefix=f".{os.path.basename(output)}.", suffix=".partial", dir=directory
    )
    os.close(fd)
    factors = (length, mass_u, velocity_u, force_u, 1.0 / time_u)
    conv = _Conversion(
        atoms,
        contacts,
        wall_contacts,
        cc,
        wc,
        perm,
        factors,
        dt,
        R,
        g,
        rho_given,
        balance_tolerance,
        key,
        drum_axis,
    )
    conv.engine = "liggghts" if preset == "liggghts" else "lammps"
    try:
        conv.run(tmp, TrajectoryWriter, progress)
        os.replace(tmp, output)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    conv.finish_warnings()
    return output


class _Conversion:
    """The state of one conversion: the first frame's beads, the notes, the residuals."""

    def __init__(
        self, atoms, contacts, wall_contacts, cc, wc, perm, factors, dt, R, g, rho, tol, units, axis
    ):
        self.atoms, self.contacts, self.cc, self.wc = atoms, contacts, cc, wc
        self.wall_contacts = wall_contacts
        self.perm = perm
        self.length, self.mass_u, self.velocity_u, self.force_u, self.omega_u = factors
        self.dt, self.R, self.g, self.rho_given, self.tol = dt, R, g, rho, tol
        self.units, self.axis = units, axis
        self.notes: list[str] = []
        self.residuals: list[tuple[int, float, float]] = []  # (step, max N, relative)
        self.dropped_zero = 0

    # ------------------------------------------------------------------ frame 0
    def _setup(self, frame: DumpFrame):
        path = self.atoms
        cols = frame.columns
        require_columns(path, frame, ["id"], "atom ids", "Add 'id' to the dump custom line")
        for names in _POSITIONS:
            if all(c in cols for c in names):
                self.pos_kind = names
                break
        else:
            raise MissingDataError(
                f"{path}: frame {frame.index} (step {frame.step}) has no positions (x y z, xu yu "
                f"zu, xs ys zs or xsu ysu zsu); its columns are {' '.join(cols)}. Add 'x y z' "
                "to the dump custom line"
            )
        self.pos_cols = [cols.index(c) for c in self.pos_kind]
        self.vel_cols = require_columns(
            path, frame, ("vx", "vy", "vz"), "velocities", "Add 'vx vy vz' to the dump custom line"
        )
        if "radius" in cols:
            self.radius_col, self.radius_factor = cols.index("radius"), 1.0
        elif "diameter" in cols:
            self.radius_col, self.radius_factor = cols.index("diameter"), 0.5
        else:
            raise MissingDataError(
                f"{path}: frame {frame.index} (step {frame.step}) has no 'radius' nor 'diameter' "
                f"column; its columns are {' '.join(cols)}. granflow needs every bead's size: "
                "add 'radius' (atom_style sphere) to the dump custom line"
            )
        self.force_cols = _optional(cols, ("fx", "fy", "fz"))
        self.omega_cols = _optional(cols, ("omegax", "omegay", "omegaz"))
        if self.wc is not None and self.wall_contacts is not None:
            self.wall_point = "point" in self.wc or None
            if self.wall_point is None and self.R is None:
                raise ValueError(
                    f"{self.wall_contacts}: wall contacts need their contact "
                    "points: pass drum_radius or map wall_columns['point']"
                )
        elif self.wc is not None:
            fix = (
                "Dump the columns of 'fix ID all wall/gran/region ... contacts' (f_ID[1] to "
                "f_ID[4]), or pass wall_columns=None for a run without wall contacts"
            )
            self.wall_flag = require_columns(
                path, frame, [self.wc["flag"]], "wall_columns flag", fix
            )[0]
            self.wall_force = require_columns(
                path, frame, self.wc["force"], "wall_columns force", fix
            )
            self.wall_point = (
                require_columns(path, frame, self.wc["point"], "wall_columns point", fix)
                if "point" in self.wc
                else None
            )
            if self.wall_point is None and self.R is None:
                raise ValueError(
                    f"{path}: wall contacts need their contact points: pass drum_radius (the "
                    "region's cylinder radius) or map the contact point columns, "
                    "wall_columns['point'] = ('f_wall[5]', 'f_wall[6]', 'f_wall[7]')"
                )
        ids = frame.data[:, cols.index("id")].astype(np.int64)
        order = np.argsort(ids, kind="stable")
        self.ids = ids[order]
        if np.any(self.ids[1:] == self.ids[:-1]):
            dup = self.ids[1:][self.ids[1:] == self.ids[:-1]]
            raise DumpError(
                f"{path}: frame {frame.index} (step {frame.step}) lists atom id "
                f"{dup[0]} more than once ({dup.size} repeats); give one dump file "
                "of one run (not concatenated processor files)"
            )
        self.n = ids.size
        data = frame.data[order]
        self.radius = data[:, self.radius_col] * self.radius_factor * self.length
        if "mass" in cols:
            self.mass = data[:, cols.index("mass")] * self.mass_u
            if self.rho_given is not None:
                self.notes.append("masses: from the dump's mass column (particle_density unused).")
        elif self.rho_given is not None:
            self.mass = self.rho_given * 4.0 / 3.0 * np.pi * self.radius**3
            self.notes.append("masses: the dump has none; m = particle_density 4/3 pi r^3.")
        else:
            raise MissingDataError(
                f"{path}: frame {frame.index} (step {frame.step}) has no 'mass' column and "
                "particle_density was not given. Add 'mass' to the dump custom line or pass "
                "particle_density= (--particle-density) in the run's units"
            )
        if not (np.all(self.radius > 0) and np.all(self.mass > 0)):
            raise DumpError(
                f"{path}: frame {frame.index}: radius and mass must be > 0 for every "
                "atom (point particles cannot be converted)"
            )
        if self.rho_given is not None:
            self.density = self.rho_given
        else:
            self.density = float(np.median(self.mass / (4.0 / 3.0 * np.pi * self.radius**3)))
        self.inertia = 0.4 * self.mass * self.radius**2
        box = frame.box[self.perm] * self.length
        periodic = frame.periodic[self.perm]
        self.period = float(box[1, 1] - box[1, 0]) if periodic[1] else None
        if periodic[0] or periodic[2]:
            self.notes.append(
                "box: periodic across x or z too; branch vectors use the minimum "
                "image there, but granflow's layout records only y's period."
            )
        if self.force_cols is None:
            self.notes.append(
                "force: the dump has no fx fy fz; per-bead force = sum of the "
                "contact records, and no force balance was checked."
            )
        elif self.g is None:
            self.notes.append(
                "force: gravity was not given, so the stored per-bead force is "
                "LAMMPS's fx fy fz, which include fix gravity (pass gravity= to "
                "subtract m g)."
            )
        if self.contacts is None:
            self.notes.append("contacts: no contact dump, so no bead-bead records.")
        if self.wc is None:
            self.notes.append("contacts: no wall columns, so no bead-wall records.")
        return _WriterArgs(self, box)

    # ------------------------------------------------------------------ each frame
    def _beads(self, frame: DumpFrame) -> np.ndarray:
        """Row order putting the frame's atoms in the order of frame 0 (checked)."""
        ids = frame.data[:, frame.column("id")].astype(np.int64)
        if ids.size == self.n:
            order = np.argsort(ids, kind="stable")
            if np.array_equal(ids[order], self.ids):
                return order
        missing = np.setdiff1d(self.ids, ids)
        extra = np.setdiff1d(ids, self.ids)
        what = []
        if missing.size:
            what.append(
                f"{missing.size} atom id(s) of the first frame are missing (first: {missing[0]})"
            )
        if extra.size:
            what.append(f"{extra.size} id(s) are new (first: {extra[0]})")
        if not what:
            what.append("some atom ids are listed twice")
        raise DumpError(
            f"{self.atoms}: frame {frame.index} (step {frame.step}): {'; '.join(what)}. granflow "
            "trajectories keep one set of beads: convert the frames before atoms were lost or "
            "inserted separately, or use 'thermo_modify lost error' in the run"
        )

    def _vectors(self, data: np.ndarray, cols, factor: float) -> np.ndarray:
        return data[:, [cols[k] for k in self.perm]] * factor

    def _positions(self, frame: DumpFrame, data: np.ndarray) -> np.ndarray:
        x = data[:, self.pos_cols]
        if self.pos_kind[0].startswith("xs"):
            lo, hi = frame.box[:, 0], frame.box[:, 1]
            x = lo + x * (hi - lo)
        return x[:, self.perm] * self.length

    def _pair_records(
        self, cframe: DumpFrame, pos: np.ndarray, box_len: np.ndarray, periodic: np.ndarray
    ):
        path, cc = self.contacts, self.cc
        fix = (
            "Name the dump local's columns in contact_columns (for the recipe of "
            "docs/importers.rst: preset='lammps')"
        )
        i1, i2 = require_columns(path, cframe, [cc["id1"], cc["id2"]], "contact_columns ids", fix)
        force = np.zeros((cframe.data.shape[0], 3))
        for triple in cc["force"]:
            force += cframe.data[
                :, require_columns(path, cframe, triple, "contact_columns force", fix)
            ]
        force = force[:, self.perm] * self.force_u
        keep = np.any(force != 0.0, axis=1)
        self.dropped_zero += int((~keep).sum())
        force = force[keep]
        a_id = cframe.data[keep, i1].astype(np.int64)
        b_id = cframe.data[keep, i2].astype(np.int64)
        a = np.searchsorted(self.ids, a_id)
        b = np.searchsorted(self.ids, b_id)
        for idx, ids, name in ((a, a_id, cc["id1"]), (b, b_id, cc["id2"])):
            idx[idx >= self.n] = 0
            bad = self.ids[idx] != ids
            if bad.any():
                raise DumpError(
                    f"{path}: frame {cframe.index} (step {cframe.step}): {int(bad.sum())} "
                    f"contact(s) name atom ids that the atoms dump {self.atoms} does not hold "
                    f"at that step (first: {name} = {ids[bad][0]}). Dump the atoms and the "
                    "contacts of the same group at the same steps"
                )
        if np.any(a == b):
            raise DumpError(
                f"{path}: frame {cframe.index} (step {cframe.step}): a contact "
                f"joins atom {a_id[a == b][0]} to itself; the box is too small for "
                "its cutoff"
            )
        swap = a > b
        a[swap], b[swap] = b[swap], a[swap]
        force[swap] *= -1.0  # the record is the force ON the lower index BY the other
        order = np.lexsort((b, a))
        a, b, force = a[order], b[order], force[order]
        if a.size > 1:
            dup = (a[1:] == a[:-1]) & (b[1:] == b[:-1])
            if dup.any():
                k = int(np.flatnonzero(dup)[0])
                raise DumpError(
                    f"{path}: frame {cframe.index} (step {cframe.step}): the pair of atoms "
                    f"{self.ids[a[k]]} and {self.ids[b[k]]} is listed twice; LAMMPS lists each "
                    "pair once with 'newton off' or 'newton on' alike: check that the file "
                    "holds one dump of one run"
                )
        branch = pos[a] - pos[b]
        for k in np.flatnonzero(periodic):
            branch[:, k] -= box_len[k] * np.round(branch[:, k] / box_len[k])
        return np.stack([a, b], axis=1).astype(np.int32), force, branch

    def _wall_local_records(self, wframe: DumpFrame, pos: np.ndarray):
        path, wc = self.wall_contacts, self.wc
        fix = (
            "Name the wall contacts dump's columns in wall_columns (for the recipe of "
            "docs/importers.rst: preset='liggghts')"
        )
        (i,) = require_columns(path, wframe, [wc["id"]], "wall_columns id", fix)
        fcols = require_columns(path, wframe, wc["force"], "wall_columns force", fix)
        pcols = (
            require_columns(path, wframe, wc["point"], "wall_columns point", fix)
            if "point" in wc
            else None
        )
        ids = wframe.data[:, i].astype(np.int64)
        bead = np.searchsorted(self.ids, ids)
        bead[bead >= self.n] = 0
        bad = self.ids[bead] != ids
        if bad.any():
            raise DumpError(
                f"{path}: frame {wframe.index} (step {wframe.step}): {int(bad.sum())} wall "
                f"contact(s) name atom ids that the atoms dump {self.atoms} does not hold at "
                f"that step (first: {wc['id']} = {ids[bad][0]}). Dump the atoms and the wall "
                "contacts of the same group at the same steps"
            )
        force = self._vectors(wframe.data, fcols, self.force_u)
        keep = np.any(force != 0.0, axis=1)
        bead, force = bead[keep], force[keep]
        if pcols is not None:
            point = self._vectors(wframe.data[keep], pcols, self.length)
        else:
            point = self._drum_points(wframe, pos[bead])
        return bead.astype(np.int32), force, pos[bead] - point

    def _drum_points(self, frame: DumpFrame, p: np.ndarray) -> np.ndarray:
        """Projections of bead centres ``p`` on the drum (axis y through the origin)."""
        rho = np.hypot(p[:, 0], p[:, 2])
        if np.any(rho == 0.0):
            raise DumpError(
                f"{self.atoms}: frame {frame.index}: a bead in wall contact "
                "sits on the drum axis; its contact point is undefined"
            )
        point = p.copy()
        point[:, 0] *= self.R / rho
        point[:, 2] *= self.R / rho
        return point

    def _wall_records(self, frame: DumpFrame, data: np.ndarray, pos: np.ndarray):
        bead = np.flatnonzero(data[:, self.wall_flag] != 0.0)
        force = self._vectors(data[bead], self.wall_force, self.force_u)
        if self.wall_point is not None:
            point = self._vectors(data[bead], self.wall_point, self.length)
        else:
            point = self._drum_points(frame, pos[bead])
        return bead.astype(np.int32), force, pos[bead] - point

    # ------------------------------------------------------------------ the run
    def run(self, tmp: str, writer_cls, progress) -> None:
        from tqdm.auto import tqdm

        areader = DumpReader(self.atoms, "ATOMS")
        clocal = _LocalFrames(self.contacts) if self.contacts else None
        wlocal = _LocalFrames(self.wall_contacts) if self.wall_contacts else None
        writer = None
        last_step = None
        bar = tqdm(
            total=areader.size,
            unit="B",
            unit_scale=True,
            disable=(None if progress is None else not progress),
            desc=os.path.basename(self.atoms),
            leave=False,
        )
        try:
            for frame in areader:
                if last_step is not None and frame.step <= last_step:
                    raise DumpError(
                        f"{self.atoms}: frame {frame.index} (line {frame.line}) is at step "
                        f"{frame.step}, not after the previous frame's step {last_step}. The "
                        "file holds two runs appended (a run restarted from an earlier "
                        "restart file): cut the file at that line, or convert each run "
                        "into its own file"
                    )
                if writer is None:
                    args = self._setup(frame)
                    writer = writer_cls(tmp, overwrite=True, **args.kwargs())
                order = self._beads(frame)
                data = frame.data[order]
                pos = self._positions(frame, data)
                vel = self._vectors(data, self.vel_cols, self.velocity_u)
                omega = (
                    None
                    if self.omega_cols is None
                    else self._vectors(data, self.omega_cols, self.omega_u)
                )
                box = frame.box[self.perm] * self.length
                box_len = box[:, 1] - box[:, 0]
                periodic = frame.periodic[self.perm]
                pairs, pforce, pbranch = (
                    np.zeros((0, 2), np.int32),
                    np.zeros((0, 3)),
                    np.zeros((0, 3)),
                )
                if clocal is not None:
                    cframe = clocal.at(frame, self.atoms)
                    if cframe is None:
                        self.notes.append(
                            clocal.reader.truncated + "; the atoms frames from "
                            f"step {frame.step} on were dropped with it."
                        )
                        break
                    pairs, pforce, pbranch = self._pair_records(cframe, pos, box_len, periodic)
                wbead, wforce, wbranch = (np.zeros(0, np.int32), np.zeros((0, 3)), np.zeros((0, 3)))
                if wlocal is not None:
                    wframe = wlocal.at(frame, self.atoms)
                    if wframe is None:
                        self.notes.append(
                            wlocal.reader.truncated + "; the atoms frames from "
                            f"step {frame.step} on were dropped with it."
                        )
                        break
                    wbead, wforce, wbranch = self._wall_local_records(wframe, pos)
                elif self.wc is not None:
                    wbead, wforce, wbranch = self._wall_records(frame, data, pos)
                contact_sum = np.zeros((self.n, 3))
                np.add.at(contact_sum, pairs[:, 0], pforce)
                np.add.at(contact_sum, pairs[:, 1], -pforce)
                np.add.at(contact_sum, wbead, wforce)
                if self.force_cols is not None:
                    fdump = self._vectors(data, self.force_cols, self.force_u)
                    weight = 0.0 if self.g is None else self.mass[:, None] * self.g
                    residual = np.abs(fdump - contact_sum - weight).max() if self.n else 0.0
                    scale = (
                        np.median(np.linalg.norm(np.concatenate([pforce, wforce]), axis=1))
                        if (pforce.shape[0] + wforce.shape[0])
                        else 0.0
                    )
                    rel = residual / scale if scale > 0 else (0.0 if residual == 0 else math.inf)
                    if self.g is not None:
                        self.residuals.append((frame.step, float(residual), float(rel)))
                    force = fdump - weight
                else:
                    force = contact_sum
                    residual = rel = math.nan
                touching = np.zeros(self.n, bool)
                touching[wbead] = True
                ke = 0.5 * float(np.sum(self.mass[:, None] * vel**2))
                if omega is not None:
                    ke += 0.5 * float(np.sum(self.inertia[:, None] * omega**2))
                observables = dict(
                    kinetic_energy=ke,
                    contact_count=pairs.shape[0],
                    wall_contact_count=wbead.size,
                    head=float(pos[:, 2].max()),
                    shoulder=float(pos[touching, 2].max()) if touching.any() else math.nan,
                    centre_of_mass=(self.mass[:, None] * pos).sum(0) / self.mass.sum(),
                    force_balance_residual=residual,
                    force_balance_relative=rel,
                )
                writer.append(
                    frame.step,
                    frame.step * self.dt,
                    position=pos,
                    velocity=vel,
                    force=force,
                    angular_velocity=omega,
                    pairs=pairs,
                    pair_force=pforce,
                    pair_branch=pbranch,
                    wall_bead=wbead,
                    wall_id=np.full(wbead.size, -1, np.int32),
                    wall_force=wforce,
                    wall_branch=wbranch,
                    observables=observables,
                    box_edges=None if self.R is not None else box_len,
                )
                last_step = frame.step
                bar.update(areader.bytes_read - bar.n)
            if writer is None:
                raise DumpError(
                    f"{self.atoms}: holds no complete frame"
                    + (f" ({areader.truncated})" if areader.truncated else "")
                    + "; nothing to convert"
                )
            if areader.truncated:
                self.notes.append(areader.truncated + ".")
            self._write_notes(writer)
        finally:
            bar.close()
            areader.close()
            for local in (clocal, wlocal):
                if local is not None:
                    local.reader.close()
            if writer is not None:
                writer.close()

    def _balance_summary(self) -> str:
        if not self.residuals:
            return ""
        first = self.residuals[0]
        worst = max(self.residuals, key=lambda r: r[2])
        return (
            f"force balance (pair + wall records + m g vs the dumped force, per bead): "
            f"first frame (step {first[0]}) {first[1]:.3g} N = {first[2]:.3g} of the median "
            f"contact force; worst (step {worst[0]}) {worst[1]:.3g} N = {worst[2]:.3g}. "
            "It closes to round-off only on a frame written at a run's set-up step: "
            "pair/local re-evaluates the forces with end-of-step velocities."
        )

    def _write_notes(self, writer) -> None:
        if self.dropped_zero:
            self.notes.append(
                f"contacts: {self.dropped_zero} dump local entries with zero "
                "force (pairs within the cutoff, not touching) were skipped."
            )
        summary = self._balance_summary()
        if summary:
            self.notes.append(summary)
        # known only once every frame is read
        attrs = {"import_notes": "\n".join(self.notes)}
        if self.residuals:
            attrs["force_balance_residual_max"] = max(r[1] for r in self.residuals)
            attrs["force_balance_relative_max"] = max(r[2] for r in self.residuals)
        writer.annotate(**attrs)

    def finish_warnings(self) -> None:
        bad = [r for r in self.residuals if not r[2] <= self.tol]
        if bad:
            worst = max(bad, key=lambda r: r[2])
            warnings.warn(
                f"{self.atoms}: the per-bead force balance is off by more than "
                f"{self.tol:g} of the median contact force in {len(bad)} of "
                f"{len(self.residuals)} frame(s) (worst: step {worst[0]}, {worst[2]:.3g}). "
                "Check contact_columns / wall_columns (the tangential part, the sign) and "
                "gravity; frames not at a run's set-up step differ by O(dt)",
                ForceBalanceWarning,
                stacklevel=3,
            )


class _LocalFrames:
    """The frames of a dump local, taken at the steps of the atoms dump."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.reader = DumpReader(path, "ENTRIES")
        self._frames = iter(self.reader)
        self._frame: DumpFrame | None = None

    def at(self, frame: DumpFrame, atoms: str) -> DumpFrame | None:
        """The frame at ``frame.step`` (skipping earlier ones); None if the file was cut off."""
        while self._frame is None or self._frame.step < frame.step:
            prev = None if self._frame is None else self._frame.step
            self._frame = next(self._frames, None)
            if self._frame is None:
                if self.reader.truncated:
                    return None
                raise DumpError(
                    f"{self.path}: has no frame at step {frame.step} (frame {frame.index} of "
                    f"{atoms}); dump it every N steps with the N of the atoms dump"
                )
            if prev is not None and self._frame.step <= prev:
                raise DumpError(
                    f"{self.path}: frame {self._frame.index} (line {self._frame.line}) is at "
                    f"step {self._frame.step}, not after step {prev}: two runs appended; cut "
                    "the file, or convert each run on its own"
                )
        if self._frame.step != frame.step:
            raise DumpError(
                f"{self.path}: has no frame at step {frame.step} (frame {frame.index} of "
                f"{atoms}; the next is at step {self._frame.step}); dump it every N steps with "
                "the N of the atoms dump"
            )
        return self._frame


class _WriterArgs:
    """The writer's keyword arguments for a conversion (built from its first frame)."""

    def __init__(self, conv: _Conversion, box: np.ndarray) -> None:
        self.conv, self.box = conv, box

    def kwargs(self) -> dict[str, Any]:
        c = self.conv
        record = {
            "importer": "granflow.readers.lammps",
            "atoms": os.path.abspath(c.atoms),
            "contacts": None if c.contacts is None else os.path.abspath(c.contacts),
            "wall_contacts": None if c.wall_contacts is None else os.path.abspath(c.wall_contacts),
            "units": c.units,
            "drum_axis": c.axis,
            "positions": list(c.pos_kind),
            "contact_columns": c.cc,
            "wall_columns": c.wc,
        }
        params = {
            "dt": c.dt,
            "bead_diameter": float(np.median(2.0 * c.radius)),
            "particle_density": float(c.density),
            "drum_radius": c.R,
            "gravity": c.g,
            "source": c.engine,
            "source_files": [
                record[k] for k in ("atoms", "contacts", "wall_contacts") if record[k]
            ],
            "source_units": c.units,
            "column_mapping": json.dumps(record, sort_keys=True),
            "force_includes_gravity": bool(c.force_cols is not None and c.g is None),
        }
        edges = None
        if c.R is not None:
            edges = np.array(
                [2 * c.R, c.period if c.period else self.box[1, 1] - self.box[1, 0], 2 * c.R]
            )
        return dict(
            radius=c.radius,
            mass=c.mass,
            species=np.zeros(c.n, np.int32),
            scene_json=json.dumps(record, sort_keys=True),
            parameters=params,
            period=c.period,
            box_edges=edges,
            angular_velocity=c.omega_cols is not None,
            observable_units={"force_balance_residual": "N", "force_balance_relative": "1"},
        )
