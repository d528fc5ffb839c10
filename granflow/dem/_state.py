"""The named groups of arrays that the DEM kernels (``_kernels.py``) take.

Each group is a :class:`typing.NamedTuple` of arrays and scalars (numba compiles them as
tuples: a field access is free, and a group of a different layout or dtype is a new
compiled specialisation, not garbage). :class:`~granflow.dem._simulate.Engine` builds the
groups once (the neighbour-list groups again at each rebuild) and keeps them as its state;
its attributes (``engine.x``, ``engine.hist``, ...) read and replace the groups' fields.

The kernels unpack a group into local arrays at their top, before any ``prange``: the
loops then see the same plain arrays as before (the parallel regions get them as separate
arguments, which the vectorised contact pass needs), and the compiled loops are the same.

All arrays are C-contiguous; float arrays float64. Shapes: N beads, M list entries, C
chunks, S spill rows, W flat walls. Zero-length arrays stand for what a scene does not
model (no friction: ``w``, ``wp``, ``tq`` and ``hist`` have no rows; no drum: the drum
arrays have none).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Beads(NamedTuple):
    """Per-bead state and constants, in the engine's bead order."""

    x: np.ndarray  #: (N, 3) positions [m]
    v: np.ndarray  #: (N, 3) velocities [m s-1] (half-step inside a step)
    w: np.ndarray  #: (N, 3) or (0, 3) angular velocities [rad s-1]
    vp: np.ndarray  #: (N, 3) predicted end-of-step velocities (the dashpots')
    wp: np.ndarray  #: (N, 3) or (0, 3) predicted angular velocities
    f: np.ndarray  #: (N, 3) contact forces [N]
    tq: np.ndarray  #: (N, 3) or (0, 3) contact torques [N m]
    x_ref: np.ndarray  #: (N, 3) positions at the last neighbour-list build [m]
    rad: np.ndarray  #: (N,) radii [m]
    mass: np.ndarray  #: (N,) masses [kg]
    inv_m: np.ndarray  #: (N,) inverse masses [kg-1]
    inv_i: np.ndarray  #: (N,) inverse moments of inertia [kg-1 m-2]


class Params(NamedTuple):
    """Constants of the run: time step, gravity, period and the bead-bead contact law."""

    dt: float  #: time step [s]
    g: np.ndarray  #: (3,) gravity [m s-2]
    period: float  #: periodic length along y [m]; 0: not periodic
    coef: np.ndarray  #: (5,) bead-bead law: kn/m, gn, kt/m, gt, mu (``contact_factors``)
    no_tension: bool  #: the normal force never pulls
    fric_pairs: bool  #: bead-bead friction (the frictional pair kernel, torques)


class NeighbourList(NamedTuple):
    """The half Verlet list in CSR form, indices as the pair kernels read them."""

    start: np.ndarray  #: (N+1,) int64: bead i's entries are ``start[i]:start[i+1]``
    owner: np.ndarray  #: (M,) uint32: the first bead of each entry
    nbr: np.ndarray  #: (M,) uint32: the second bead of each entry (> owner)


class NearList(NamedTuple):
    """The entries of the list that can touch before any bead moves ``gap / 2``.

    Made from the neighbour list by :func:`~granflow.dem._kernels.split_near` (when
    the list is built, and again whenever a bead has moved ``gap / 2`` since the last
    split): every entry whose surfaces are closer than ``gap`` or that is flagged
    (``touch``), in list order, chunk c's in ``k[start[bounds[c]]:end[c]]``. No other
    entry can touch while no bead has moved ``gap / 2`` since the split (its surfaces
    can have closed by less than ``gap``), so pass 1 of the pair kernels scans these
    entries alone and selects exactly the entries a scan of the whole list would.
    """

    k: np.ndarray  #: (M,) uint32: the entry's index in the list
    i: np.ndarray  #: (M,) uint32: its first bead
    j: np.ndarray  #: (M,) uint32: its second bead
    end: np.ndarray  #: (C,) int64: the end of chunk c's near entries
    gap: float  #: surface gap [m] within which an entry is near; inf: every entry


class PairState(NamedTuple):
    """Per-entry contact state of the list."""

    hist: np.ndarray  #: (M, 3) or (0, 3) tangential springs [m]
    fpair: np.ndarray  #: (M, 3) force on the first bead [N] (written in a storing step)
    touch: np.ndarray  #: (M,) uint8 flags: 0 apart, 1 touching, 2 the step it ended


class Chunks(NamedTuple):
    """The fixed cut of the beads into units of parallel work, and their spill buffers."""

    bounds: np.ndarray  #: (C+1,) int64: chunk c owns beads ``bounds[c]:bounds[c+1]``
    spill_off: np.ndarray  #: (C+1,) int64: chunk c's spill rows
    spill_f: np.ndarray  #: (S, 3) forces on second beads beyond a chunk (bead bounds[c+1]+s)
    spill_t: np.ndarray  #: (S, 3) or (0, 3) their torques


class PairScratch(NamedTuple):
    """Scratch of the pair kernels, one row per list entry (distinct 1-D arrays).

    ``selk`` and ``gd`` (pass 1) serve both pair kernels; the per-contact results of the
    frictional contact pass (``of*``, ``oc*``, ``oh*``, ``otc``) have zero length in a
    frictionless run.
    """

    selk: np.ndarray  #: (M,) uint32 selected entries
    gd: np.ndarray  #: their squared distance [m2]
    ofx: np.ndarray  #: force on the first bead
    ofy: np.ndarray
    ofz: np.ndarray
    ocx: np.ndarray  #: c = -(n x f_t) (torques R_i c, R_j c)
    ocy: np.ndarray
    ocz: np.ndarray
    ohx: np.ndarray  #: spring
    ohy: np.ndarray
    ohz: np.ndarray
    otc: np.ndarray  #: uint8 flag


class DrumState(NamedTuple):
    """The rotating drum (axis y through the origin): geometry, speed, law and contacts."""

    radius: float  #: inner radius [m]; 0: no drum
    rpm: float  #: speed [rev min-1]
    rpm_final: float  #: speed at the end of the ramp; NaN: no ramp
    ramp_steps: int  #: steps of the ramp (1 without one)
    coef: np.ndarray  #: (5,) bead-drum law
    hist: np.ndarray  #: (N, 3) or (0, 3) tangential springs
    touch: np.ndarray  #: (N,) or (0,) uint8 flags
    force: np.ndarray  #: (N, 3) or (0, 3) force on each bead [N]
    #: (K,) uint32: the beads that can reach the drum before the next list rebuild
    #: (``_kernels.drum_shell``); only they are visited for drum contacts
    shell: np.ndarray


class Walls(NamedTuple):
    """Flat walls (half-spaces): a point and the unit normal into the beads' side each."""

    p: np.ndarray  #: (W, 3) points [m]
    n: np.ndarray  #: (W, 3) unit normals
    coef: np.ndarray  #: (W, 5) bead-wall laws
    hist: np.ndarray  #: (N*W, 3) or (0, 3) springs, slot i*W + k
    touch: np.ndarray  #: (N*W,) uint8 flags
    force: np.ndarray  #: (N*W, 3) force on the bead [N]


def field(group: str, name: str, doc: str = "") -> property:
    """An attribute that reads ``getattr(self, group).name`` and replaces it on assignment."""

    def get(self):
        return getattr(getattr(self, group), name)

    def set_(self, value):
        setattr(self, group, getattr(self, group)._replace(**{name: value}))

    return property(get, set_, doc=doc or f"``{group}.{name}``")
