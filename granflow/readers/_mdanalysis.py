"""An MDAnalysis Universe from an H5MD trajectory, topology included.

The topology comes from the trajectory itself (``/particles/<group>/radius``, ``mass``,
``species``), so no separate topology file is needed; :class:`GranflowParser` is
registered with MDAnalysis under ``topology_format="GRANFLOW"``.
"""

from __future__ import annotations

import os

import MDAnalysis as mda
import numpy as np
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
from MDAnalysis.topology.base import TopologyReaderBase

from ._errors import MissingParameterError
from ._h5md_reader import GranflowReader, H5MDSource

__all__ = ["GranflowParser", "universe"]


class GranflowParser(TopologyReaderBase):
    """Topology of an H5MD trajectory from its per-particle constants.

    Reads ``radius`` -> ``radii`` [m], ``mass`` -> ``masses`` [kg] and ``species`` ->
    ``types`` (as strings) from the particle group. Files without radii or masses (for
    example MDAnalysis-written ones) get them from ``bead_diameter`` [m] and
    ``particle_density`` [kg m-3] when these are given (monodisperse spheres,
    ``m = rho_p pi d^3 / 6``); otherwise the attribute is left out.
    """

    format = "GRANFLOW"

    def parse(self, bead_diameter: float | None = None,
              particle_density: float | None = None, units: dict | None = None,
              particle_group: str | None = None, **kwargs):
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


def universe(path: str | os.PathLike, *, contacts: bool = True,
             bead_diameter: float | None = None, particle_density: float | None = None,
             units: dict | None = None, particle_group: str | None = None) -> mda.Universe:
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
        bead_diameter=bead_diameter, particle_density=particle_density, units=units,
        particle_group=particle_group,
    )
    return mda.Universe(
        top, os.fspath(path), format=GranflowReader, contacts=contacts, units=units,
        particle_group=particle_group, to_guess=(),
    )
