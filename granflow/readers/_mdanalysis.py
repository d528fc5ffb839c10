"""The MDAnalysis side of granflow's readers: a trajectory reader, a topology parser, a Universe.

:class:`GranflowReader` is an MDAnalysis reader built on the documented template of
:class:`MDAnalysis.coordinates.base.ReaderBase`: it implements ``n_frames``,
``_read_frame``, ``_read_next_timestep``, ``_reopen`` and ``close``, and fills each
timestep from :class:`granflow.h5md.H5MDSource` (float64 SI reads, the file's layout
known there). :class:`GranflowParser` takes the topology from the trajectory itself
(``/particles/<group>/radius``, ``mass``, ``species``), so no separate topology file is
needed. Both are registered with MDAnalysis under the format string ``"GRANFLOW"``
(``format="GRANFLOW"``, ``topology_format="GRANFLOW"``, or a file ending in
``.granflow``); :func:`universe` puts them together.
"""

from __future__ import annotations

import os

import MDAnalysis as mda
import numpy as np
from MDAnalysis.coordinates import core
from MDAnalysis.coordinates.base import ReaderBase
from MDAnalysis.core.topology import Topology
from MDAnalysis.core.topologyattrs import (
    Atomids,
    Atomnames,
    Atomtypes,
    Masses,
    Radii,
    Resids,
    Resnums,
    Segids,
)
from MDAnalysis.lib.util import store_init_arguments
from MDAnalysis.topology.base import TopologyReaderBase

from granflow.errors import MissingParameterError, TrajectoryError
from granflow.h5md import SI_UNITS, H5MDSource

__all__ = ["GranflowReader", "GranflowParser", "universe"]

# per-particle elements MDAnalysis's Timestep has a slot for
_TIMESTEP_ELEMENTS = ("position", "velocity", "force")


class GranflowReader(ReaderBase):
    """MDAnalysis reader for granflow's H5MD trajectories (and other H5MD files), in SI.

    Registered with MDAnalysis as ``format="GRANFLOW"``; use it through
    :func:`granflow.readers.universe` or
    ``MDAnalysis.Universe(path, format="GRANFLOW", topology_format="GRANFLOW")``.

    Differences from MDAnalysis's own :class:`~MDAnalysis.coordinates.H5MD.H5MDReader`:
    SI units are accepted (and any H5MD unit is converted to SI: lengths in m, time in s,
    velocities in m s-1, forces in N; ``reader.units`` says so, and ``convert_units`` is
    accepted for MDAnalysis's API but converts nothing further), the particle group is
    granflow's ``beads`` (or ``trajectory``, or the first group with positions), a
    trailing partial frame is ignored, each frame's contacts are in
    ``ts.data["contacts"]`` (a :class:`~granflow.h5md.Contacts`) when the file has them,
    angular velocities [rad s-1] in ``ts.data["angular_velocity"]`` (float64, (N, 3)),
    the integrator step in ``ts.data["step"]`` and each ``/observables`` series under its
    name.

    Box: a granflow drum is periodic along y only, but MDAnalysis knows only fully
    periodic or open boxes. For a mixed boundary, ``ts.dimensions`` holds the periodic
    y length and, along the open axes, twice the particles' extent plus one: then
    MDAnalysis's minimum image never wraps across an open axis, and distances across
    the periodic seam are right.

    Parameters
    ----------
    filename : str
        The H5MD file.
    convert_units : bool
        Accepted for MDAnalysis's reader API; values are SI either way.
    contacts : bool
        Read each frame's contacts into ``ts.data["contacts"]`` (default True).
    units : dict, optional
        Unit overrides per element, see :class:`~granflow.h5md.H5MDSource`.
    particle_group : str, optional
        Group under ``/particles`` to read.
    """

    format = "GRANFLOW"
    units = dict(SI_UNITS)

    @store_init_arguments
    def __init__(
        self,
        filename,
        convert_units=True,
        *,
        contacts: bool = True,
        units: dict | None = None,
        particle_group: str | None = None,
        **kwargs,
    ):
        super().__init__(filename, convert_units=convert_units, **kwargs)
        self.filename = os.fspath(filename)
        self._read_contacts = contacts
        self._source_kwargs = {"units": units, "particle_group": particle_group}
        self._source = H5MDSource(self.filename, **self._source_kwargs)
        src = self._source
        if src.n_frames == 0:
            src.close()
            raise TrajectoryError(
                f"{self.filename}: /particles/{src.particle_group}/position has no complete "
                "frame (a run killed before its first snapshot). Fix: rerun it, or resume "
                "it (granflow simulate --resume) if it has a checkpoint."
            )
        self.n_atoms = src.n_atoms
        self._elements = [e for e in _TIMESTEP_ELEMENTS if e in src.elements]
        self.units = dict(SI_UNITS)
        position = src.elements["position"].value
        self.compression = position.compression
        self.compression_opts = position.compression_opts
        self.ts = self._Timestep(
            self.n_atoms,
            positions="position" in self._elements,
            velocities="velocity" in self._elements,
            forces="force" in self._elements,
            **self._ts_kwargs,
        )
        if len(src.time) >= 2 and "dt" not in self.ts.data:
            self.ts.data["dt"] = float(src.time[1] - src.time[0])  # [s]
        self._frame = -1
        self._read_next_timestep()

    @staticmethod
    def parse_n_atoms(filename, **kwargs):
        with H5MDSource(filename) as src:
            return src.n_atoms

    @property
    def source(self) -> H5MDSource:
        """The underlying :class:`~granflow.h5md.H5MDSource` (float64 SI reads, contacts)."""
        return self._source

    @property
    def n_frames(self) -> int:
        """Complete frames in the file (``len(position/step)``)."""
        return self._source.n_frames

    def _read_next_timestep(self, ts=None):
        if self._frame + 1 >= self.n_frames:
            raise OSError(f"{self.filename}: no frame after frame {self._frame}")
        return self._read_frame(self._frame + 1, ts)

    def _read_frame(self, frame, ts=None):
        src = self._source
        if not 0 <= frame < src.n_frames:
            raise OSError(f"{self.filename}: frame {frame} out of range ({src.n_frames} frames)")
        self._frame = frame
        ts = self.ts if ts is None else ts
        ts.frame = frame
        ts.time = float(src.time[frame])
        ts.data["step"] = int(src.step[frame])
        for key, dset in src.observables.items():
            ts.data[key] = dset[frame]
        data = src.read_frame(frame, elements=self._elements)
        if "position" in data:
            ts.positions[:] = data["position"]
        if "velocity" in data:
            ts.velocities[:] = data["velocity"]
        if "force" in data:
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

    def _reopen(self):
        """Open the file afresh and stand before the first frame.

        A new :class:`~granflow.h5md.H5MDSource` rather than a rewind: a live run's
        frames committed since the last opening become visible (``n_frames`` grows).
        """
        self.close()
        self._source = H5MDSource(self.filename, **self._source_kwargs)
        self._frame = -1

    def close(self):
        """Close the file (idempotent; :meth:`_reopen` opens it again)."""
        if getattr(self, "_source", None) is not None:
            self._source.close()


class GranflowParser(TopologyReaderBase):
    """Topology of an H5MD trajectory from its per-particle constants.

    Reads ``radius`` -> ``radii`` [m], ``mass`` -> ``masses`` [kg] and ``species`` ->
    ``types`` (as strings) from the particle group. Files without radii or masses (for
    example MDAnalysis-written ones) get them from ``bead_diameter`` [m] and
    ``particle_density`` [kg m-3] when these are given (monodisperse spheres,
    ``m = rho_p pi d^3 / 6``); otherwise the attribute is left out.
    """

    format = "GRANFLOW"

    def parse(
        self,
        bead_diameter: float | None = None,
        particle_density: float | None = None,
        units: dict | None = None,
        particle_group: str | None = None,
        **kwargs,
    ):
        with H5MDSource(self.filename, units=units, particle_group=particle_group) as src:
            n = src.n_atoms
            radius, mass, species = src.radius, src.mass, src.species
            params = src.parameters
        d = bead_diameter if bead_diameter is not None else params.get("bead_diameter")
        rho = particle_density if particle_density is not None else params.get("particle_density")
        if radius is None and d is not None:
            radius = np.full(n, 0.5 * float(d))
        if mass is None and radius is not None and rho is not None:
            mass = float(rho) * (4.0 / 3.0) * np.pi * radius**3
        types = (
            np.array([str(s) for s in species], dtype=object)
            if species is not None
            else np.array(["bead"] * n, dtype=object)
        )
        attrs = [
            Atomids(np.arange(1, n + 1)),
            Atomnames(types.copy()),
            Atomtypes(types),
            Resids(np.array([1])),
            Resnums(np.array([1])),
            Segids(np.array(["BEADS"], dtype=object)),
        ]
        if radius is not None:
            attrs.append(Radii(np.asarray(radius, dtype=np.float64)))
        if mass is not None:
            attrs.append(Masses(np.asarray(mass, dtype=np.float64)))
        return Topology(n, 1, 1, attrs=attrs, atom_resindex=np.zeros(n, dtype=np.int64))


def universe(
    path: str | os.PathLike,
    *,
    contacts: bool = True,
    bead_diameter: float | None = None,
    particle_density: float | None = None,
    units: dict | None = None,
    particle_group: str | None = None,
) -> mda.Universe:
    """Open an H5MD trajectory as an :class:`MDAnalysis.Universe`, in SI units.

    The Universe streams one frame at a time (nothing is loaded into memory); radii,
    masses, species and the box come from the file. Positions are in m, velocities in
    m s-1, forces in N, time in s (``u.trajectory.units``), converted from the file's
    ``unit`` attributes (so MDAnalysis-written files in Angstrom and ps read in SI too).
    MDAnalysis stores coordinates as float32; for full precision read
    ``u.trajectory.source.read_frame(i)``.

    Because lengths are in metres (not MDAnalysis's Angstrom), give analysis parameters
    that carry units in SI too (``InterRDF(..., range=(0, 0.01))`` is 0 to 10 mm), and do
    not write this Universe with MDAnalysis writers that expect Angstrom.

    Parameters
    ----------
    path : str or os.PathLike
        The H5MD file (granflow's layout, docs/h5md.rst, or any H5MD file with positions).
    contacts : bool
        Put each frame's contacts in ``u.trajectory.ts.data["contacts"]``
        (a :class:`~granflow.readers.Contacts`), default True. See also
        :func:`granflow.readers.contacts`.
    bead_diameter : float, optional
        Bead diameter [m], for files without per-particle radii.
    particle_density : float, optional
        Particle density [kg m-3], for files without per-particle masses.
    units : dict, optional
        Units for datasets whose ``unit`` attribute is missing or wrong, by element
        name, e.g. ``{"position": "nm", "time": "ps"}``.
    particle_group : str, optional
        The group under ``/particles`` (default ``beads``, else ``trajectory``, else the
        first with positions).

    Returns
    -------
    MDAnalysis.Universe

    Raises
    ------
    TrajectoryError
        (a subclass) for files that are not HDF5, truncated, incomplete or inconsistent.

    Examples
    --------
    >>> u = granflow.readers.universe("run.h5")              # doctest: +SKIP
    >>> for ts in u.trajectory:                               # doctest: +SKIP
    ...     print(ts.time, u.atoms.center_of_mass(), ts.data["contacts"].n_pairs)
    """
    for name, value in (("bead_diameter", bead_diameter), ("particle_density", particle_density)):
        if value is not None and not (np.isfinite(value) and value > 0):
            raise MissingParameterError(
                f"{os.fspath(path)}: {name} = {value!r}; expected a positive number in SI "
                f"units ({'m' if name == 'bead_diameter' else 'kg m-3'})."
            )
    top = GranflowParser(os.fspath(path)).parse(
        bead_diameter=bead_diameter,
        particle_density=particle_density,
        units=units,
        particle_group=particle_group,
    )
    return mda.Universe(
        top,
        os.fspath(path),
        format=GranflowReader,
        contacts=contacts,
        units=units,
        particle_group=particle_group,
        to_guess=(),
    )
