"""The granflow H5MD layout, defined once: paths, record schemas, units and versions.

Every path, dataset name and unit string of a granflow trajectory that the writer creates
or a reader looks up comes from this module; ``docs/h5md.rst`` is its prose description.
The layout is H5MD 1.1 plus the declared ``granflow`` module (ragged contact lists under
``/contacts``, a restart checkpoint under ``/granflow``).

Changing a name here changes the file format: bump :data:`GRANFLOW_MODULE_VERSION` and
say so in ``docs/h5md.rst``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = [
    "H5MD_VERSION",
    "UNITS_MODULE_VERSION",
    "GRANFLOW_MODULE_VERSION",
    "UNIT_SYSTEM",
    "H5MD",
    "UNITS_MODULE",
    "GRANFLOW_MODULE",
    "PARTICLES_ROOT",
    "PARTICLE_GROUP",
    "FOREIGN_PARTICLE_GROUPS",
    "PARTICLES",
    "STEP",
    "TIME",
    "STEP_UNIT",
    "TIME_UNIT",
    "Element",
    "ELEMENTS",
    "CONSTANTS",
    "BOX",
    "BOX_EDGES",
    "CONTACTS",
    "Record",
    "CONTACT_SCHEMA",
    "CONTACT_INDEX",
    "DRUM_WALL",
    "OBSERVABLES",
    "OBSERVABLE_UNITS",
    "OBSERVABLE_SHAPES",
    "REQUIRED_OBSERVABLES",
    "OUTSIDE_DRUM",
    "OPTIONAL_OBSERVABLE_UNITS",
    "PARAMETERS",
    "SCENE",
    "CHECKPOINT_ROOT",
    "CHECKPOINT_LINK",
    "CHECKPOINT_SLOTS",
    "element_path",
    "contact_path",
    "observable_path",
]

#: ``/h5md`` ``version``: the H5MD specification the file follows
H5MD_VERSION = (1, 1)
#: ``/h5md/modules/units`` ``version`` (every dataset carries a ``unit`` attribute)
UNITS_MODULE_VERSION = (1, 0)
#: ``/h5md/modules/granflow`` ``version``: this layout's additions to H5MD
GRANFLOW_MODULE_VERSION = (1, 0)
UNIT_SYSTEM = "SI"

H5MD = "/h5md"
UNITS_MODULE = "/h5md/modules/units"
GRANFLOW_MODULE = "/h5md/modules/granflow"

#: the H5MD particles root (one subgroup per particle group)
PARTICLES_ROOT = "/particles"
PARTICLE_GROUP = "beads"
#: particle groups of other writers, tried in this order after ``beads``
#: (MDAnalysis's H5MDWriter writes ``trajectory``)
FOREIGN_PARTICLE_GROUPS = ("trajectory",)
PARTICLES = f"{PARTICLES_ROOT}/{PARTICLE_GROUP}"

# One commit point for the whole file: every other time series hard-links these two, and
# the number of frames is their length (docs/h5md.rst, "One commit point").
STEP = f"{PARTICLES}/position/step"
TIME = f"{PARTICLES}/position/time"
STEP_UNIT = "1"
TIME_UNIT = "s"


class Element(NamedTuple):
    """A per-particle time series under :data:`PARTICLES` (value shape (T, N, 3))."""

    unit: str
    #: the physical quantity, a key of :data:`granflow.h5md.units.DIMENSIONS`
    quantity: str


#: per-particle time series, in the order they are written
ELEMENTS: dict[str, Element] = {
    "position": Element("m", "length"),
    "velocity": Element("m s-1", "velocity"),
    "force": Element("N", "force"),
    # only when the scene models rotations (friction > 0)
    "angular_velocity": Element("rad s-1", "angular_velocity"),
}

#: time-independent per-particle datasets: name -> (unit, quantity or None for an index)
CONSTANTS: dict[str, tuple[str, str | None]] = {
    "radius": ("m", "length"),
    "mass": ("kg", "mass"),
    "species": ("1", None),
}

BOX = f"{PARTICLES}/box"
BOX_EDGES = f"{BOX}/edges"

CONTACTS = "/contacts"


class Record(NamedTuple):
    """One column of a ragged contact list: rows of all snapshots concatenated."""

    name: str
    #: shape of one row
    trailing: tuple[int, ...]
    dtype: type
    unit: str
    #: the physical quantity (unit conversion), None for an index
    quantity: str | None


#: the record columns of each contact list under :data:`CONTACTS`
CONTACT_SCHEMA: dict[str, tuple[Record, ...]] = {
    "bead_bead": (
        Record("pairs", (2,), np.int32, "1", None),
        Record("force", (3,), np.float64, "N", "force"),
        Record("branch", (3,), np.float64, "m", "length"),
    ),
    "bead_wall": (
        Record("bead", (), np.int32, "1", None),
        Record("wall", (), np.int32, "1", None),
        Record("force", (3,), np.float64, "N", "force"),
        Record("branch", (3,), np.float64, "m", "length"),
    ),
}
#: per-snapshot index of each contact list: snapshot t owns rows offset[t]:offset[t]+count[t]
CONTACT_INDEX = ("offset", "count")
#: ``wall`` value of a bead-drum contact (k >= 0 is the scene's ``walls[k]``)
DRUM_WALL = -1

OBSERVABLES = "/observables"
#: units of the observables every snapshot carries; extra observables default to "1"
OBSERVABLE_UNITS: dict[str, str] = {
    "kinetic_energy": "J",
    "contact_count": "1",
    "wall_contact_count": "1",
    "head": "m",
    "shoulder": "m",
    "centre_of_mass": "m",
}
REQUIRED_OBSERVABLES = tuple(OBSERVABLE_UNITS)
#: beads wholly outside the drum (or not finite) at the snapshot: written by drum runs;
#: nonzero means the integration blew up or the scene drove beads through the wall
OUTSIDE_DRUM = "beads_outside_drum"
#: units of the observables some runs carry (drum runs: :data:`OUTSIDE_DRUM`)
OPTIONAL_OBSERVABLE_UNITS: dict[str, str] = {OUTSIDE_DRUM: "1"}
#: shape of one snapshot's value of the non-scalar standard observables
OBSERVABLE_SHAPES: dict[str, tuple[int, ...]] = {"centre_of_mass": (3,)}

PARAMETERS = "/parameters"
SCENE = f"{PARAMETERS}/scene"

CHECKPOINT_ROOT = "/granflow"
# double-buffered: the link names the newest complete slot (docs/h5md.rst, "Writer")
CHECKPOINT_LINK = f"{CHECKPOINT_ROOT}/checkpoint"
CHECKPOINT_SLOTS = (f"{CHECKPOINT_ROOT}/checkpoint_a", f"{CHECKPOINT_ROOT}/checkpoint_b")


def element_path(name: str, group: str = PARTICLE_GROUP) -> str:
    """``/particles/<group>/<name>``: the group of a per-particle time series or constant."""
    return f"{PARTICLES_ROOT}/{group}/{name}"


def contact_path(kind: str) -> str:
    """``/contacts/<kind>`` for a key of :data:`CONTACT_SCHEMA`."""
    if kind not in CONTACT_SCHEMA:
        raise KeyError(f"contact list {kind!r} is not one of {sorted(CONTACT_SCHEMA)}")
    return f"{CONTACTS}/{kind}"


def observable_path(name: str) -> str:
    """``/observables/<name>``: the time series group of one observable."""
    return f"{OBSERVABLES}/{name}"
