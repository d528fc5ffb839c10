"""The DEM driver: :class:`Engine` (state + stepping) and :func:`simulate` (a run to H5MD).

Time step
---------
The default is ``dt = tc_min / 50`` (``tc_min``: the shortest contact duration of the
scene's materials), which realises en within 0.25 % and tc within 0.05 % in two-body
collisions (``benchmarks/bench_dem.py`` measures the error against tc/dt; the reference
study used tc/81). A dt above the
stability limit of one contact, ``dt_max = 2 (sqrt(1 + zeta^2) - zeta) / w0`` (central
differences with damping ratio ``zeta``, natural frequency ``w0 = sqrt(k/m)``, over the
normal and tangential springs of every contact type), is always refused; a packing
(a bead in several contacts oscillates faster) loses energy conservation from 0.45-0.55 x
that limit (measured on drums, ``docs/stability.rst``), so by default dt is refused
above :func:`packing_limit` = 0.4 x; ``dt_limit="contact"`` allows up to the one-contact
limit for studies of isolated contacts. A dt with ``tc/dt < 20`` gets a warning (errors
above ~1 %). A run that blows up anyway stops with :class:`UnstableRunError`.

Neighbour list
--------------
Verlet list of pairs whose surfaces are closer than ``skin`` (default 0.1 bead diameter,
0.3 mm for 3 mm beads), rebuilt when a bead has moved more than ``skin / 2``.
:func:`simulate` steps the beads in cell order and re-sorts them at every rebuild
(``Engine(resort=True)``, ``granflow.dem._reorder``): beads close in space stay close in
memory as the bed mixes (a mixed order runs at 0.39x on the 65 880-bead reference scene,
0.67x on the 7320-bead scaled drum; a re-sort costs ~15 % of a rebuild, <1 % of a run:
docs/benchmarks/dem.rst, *Scale*).
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import time as _time
import warnings

import numpy as np

from granflow.errors import TimeStepError, TimeStepWarning, UnstableRunError
from granflow.h5md.layout import OUTSIDE_DRUM

from . import _kernels as K
from . import _neighbours as NB
from . import _reorder as RO
from . import _threads
from ._materials import contact_factors
from ._scene import Scene
from ._state import (
    Beads,
    Chunks,
    DrumState,
    NearList,
    NeighbourList,
    PairScratch,
    PairState,
    Params,
    Walls,
    field,
)

__all__ = [
    "Engine",
    "simulate",
    "SimulationResult",
    "default_dt",
    "stability_limit",
    "packing_limit",
    "TimeStepError",
    "UnstableRunError",
    "TimeStepWarning",
]


#: Default time step as a fraction of the shortest contact duration.
DT_FRACTION = 1.0 / 50.0
#: Below this tc/dt the integrator warns (en and tc errors above ~1 %).
WARN_TC_OVER_DT = 20.0


#: The pair loop's beads are cut into a fixed number of chunks, a property of the run
#: (chosen from the bead count, stored in the checkpoint): each chunk owns the forces of
#: its beads, with a spill buffer for the second beads beyond them, so the sums, and the
#: trajectory, are the same bit for bit whatever the number of threads and whatever the
#: machine (``NUMBA_NUM_THREADS``). At most this many threads share the pair loop.
MAX_CHUNKS = 16
#: the near list's gap as a fraction of the skin (Engine's ``near_gap``): pass 1 then scans
#: the ~2/3 of the entries within skin/8, and the list is split ~8 times between two
#: builds, at the cost of about one pass 1 each (docs/benchmarks/dem.rst)
NEAR_GAP_OF_SKIN = 1.0 / 8.0
#: Beads per chunk, at least: a chunk's spill layer is a fixed cost (8 chunks of the
#: scaled drum's 7320 beads: 0.97x the speed of 2 at one thread; docs/benchmarks/dem.rst).
CHUNK_MIN_BEADS = 1024


def chunk_count(n_beads: int) -> int:
    """The run's chunk count: the largest power of two (so that 1, 2, 4, ... threads share
    the chunks evenly) up to :data:`MAX_CHUNKS` with at least :data:`CHUNK_MIN_BEADS`
    beads per chunk. Scenes under 2048 beads get one chunk: their pair loop runs on one
    thread whatever ``threads`` (the engine's other loops still use them)."""
    c = 1
    while 2 * c <= MAX_CHUNKS and n_beads >= 2 * c * CHUNK_MIN_BEADS:
        c *= 2
    return c


def _legacy_chunk_count(n_beads: int) -> int:
    """The chunk count of a checkpoint that does not record one (granflow before the
    count was a property of the run: numba's thread pool size, capped at 8)."""
    import numba

    return max(1, min(8, int(numba.config.NUMBA_NUM_THREADS), n_beads))


#: Scenes with fewer beads run on one thread unless threads are given: the per-step work is
#: too small to pay for the threads' launch (3-5x slower on two busy cores at 146 beads).
AUTO_SERIAL_BELOW = 2000


def _coefficients(scene: Scene):
    nt = scene.no_tension
    bb = contact_factors(scene.material, None, no_tension=nt)
    drum = (
        contact_factors(scene.material, scene.drum.material, no_tension=nt)
        if scene.drum is not None
        else np.zeros(5)
    )
    walls = np.array(
        [contact_factors(scene.material, w.material, no_tension=nt) for w in scene.walls],
        dtype=np.float64,
    ).reshape(len(scene.walls), 5)
    return bb, drum, walls


def _contact_types(scene: Scene):
    bb, drum, walls = _coefficients(scene)
    rows = [bb]
    if scene.drum is not None:
        rows.append(drum)
    rows.extend(walls)
    return np.array(rows)


def stability_limit(scene: Scene) -> float:
    """Largest stable time step of one contact of the scene [s] (see module docstring)."""
    limit = math.inf
    for kf, gf, ktf, gtf, _ in _contact_types(scene):
        for k, g in ((kf, gf), (ktf, gtf)):
            w0 = math.sqrt(k)
            zeta = g / (2.0 * w0)
            limit = min(limit, 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta) / w0)
    return limit


def default_dt(scene: Scene) -> float:
    """``tc_min / 50`` [s], tc_min the shortest contact duration of the scene's contacts."""
    tcs = [scene.material.contact_duration]
    if scene.drum is not None:
        tcs.append(scene.drum.material.contact_duration)
    tcs.extend(w.material.contact_duration for w in scene.walls)
    return min(tcs) * DT_FRACTION


#: fraction of the one-contact limit a packing is stable to (measured on a drum; the
#: table is in docs/stability.rst): the refusal of the default ``dt_limit="packing"``
DENSE_STABLE_FRACTION = 0.4
#: what ``dt_limit`` may be: the packing limit (default) or the one-contact limit
DT_LIMITS = ("packing", "contact")


def packing_limit(scene: Scene) -> float:
    """Largest time step a packing of the scene runs stably with [s]:
    :data:`DENSE_STABLE_FRACTION` x :func:`stability_limit`.

    A bead in several contacts oscillates faster than in one: measured on drums of 110,
    329 and 3660 beads (two to four seeds; docs/stability.rst), the kinetic energy stays
    that of the tc/50 run up to 0.4 x the one-contact limit in every run and grows 3 to
    100 fold from 0.45 x (3660 beads), 0.5 x (329) or 0.55 x (110); at 1.0 x every run
    blows up within 0.5 s.
    """
    return DENSE_STABLE_FRACTION * stability_limit(scene)


def check_dt(scene: Scene, dt: float, dt_limit: str = "packing") -> float:
    """Validate a time step: refuse above the stability limit, warn when tc/dt < 20.

    ``dt_limit="packing"`` (default) refuses above :func:`packing_limit`;
    ``dt_limit="contact"`` only above the one-contact :func:`stability_limit` (for studies
    of isolated contacts: two-body collisions, a bead on a wall), with a warning above the
    packing limit.
    """
    if dt_limit not in DT_LIMITS:
        raise TimeStepError(f"dt_limit must be one of {DT_LIMITS}; got {dt_limit!r}")
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise TimeStepError(f"dt must be a number of seconds; got {dt!r}") from None
    if not (math.isfinite(dt) and dt > 0):
        raise TimeStepError(f"dt must be > 0 s; got {dt!r}")
    limit = stability_limit(scene)
    dense = DENSE_STABLE_FRACTION * limit
    if dt > limit:
        raise TimeStepError(
            f"dt = {dt:.6g} s is above the stability limit {limit:.6g} s of the stiffest "
            f"contact; use dt <= {dense:.6g} s, the limit of a packing (default tc/50 = "
            f"{default_dt(scene):.6g} s)"
        )
    if dt > dense:
        text = (
            f"dt = {dt:.6g} s is {dt / limit:.2f} x the one-contact stability limit "
            f"{limit:.6g} s, above the limit of a packing {dense:.6g} s "
            f"({DENSE_STABLE_FRACTION:g} x; measured on drums: the kinetic energy grows "
            "3 to 100 fold from 0.45-0.55 x; docs/stability.rst)"
        )
        if dt_limit == "packing":
            raise TimeStepError(
                f"{text}; use dt <= {dense:.6g} s (default tc/50 = {default_dt(scene):.6g} "
                's), or dt_limit="contact" for a study of isolated contacts'
            )
        warnings.warn(
            f"{text}; a packing will blow up. Use dt <= {dense:.6g} s",
            TimeStepWarning,
            stacklevel=3,
        )
    tc = default_dt(scene) / DT_FRACTION
    if tc / dt < WARN_TC_OVER_DT:
        warnings.warn(
            f"dt = {dt:.6g} s resolves the contact duration tc = {tc:.6g} s with only "
            f"{tc / dt:.1f} steps: restitution and contact duration errors of several percent; "
            f"use dt <= tc/{WARN_TC_OVER_DT:.0f} = {tc / WARN_TC_OVER_DT:.6g} s",
            TimeStepWarning,
            stacklevel=3,
        )
    return dt


_STATE_ARRAYS = (
    "x",
    "v",
    "w",
    "f",
    "tq",
    "x_ref",
    "start",
    "nbr",
    "hist",
    "touch",
    "drum_hist",
    "drum_touch",
    "wall_hist",
    "wall_touch",
)


def _same_flags(new: np.ndarray, like: np.ndarray) -> np.ndarray:
    """``new``, read-only if ``like`` is (the kernels' types stay those of ``like``)."""
    if not like.flags.writeable:
        new.flags.writeable = False
    return new


class Engine:
    """The integrator state of a scene, stepped in place (velocity Verlet).

    Parameters
    ----------
    scene : Scene
    dt : float, optional
        Time step [s]; default ``tc_min / 50``.
    skin : float, optional
        Verlet skin [m]; default 0.1 x the largest bead diameter.
    state : dict, optional
        A checkpoint (:meth:`state`) to continue from instead of the scene's beads.
    dt_limit : {"packing", "contact"}
        Which stability limit ``dt`` is refused above (:func:`check_dt`): a packing's
        (default, :func:`packing_limit`) or one contact's (:func:`stability_limit`, for
        isolated contacts).
    near_gap : float, optional
        Surface gap [m] of the near list (:class:`~granflow.dem._state.NearList`): the
        entries of the neighbour list that pass 1 of the pair kernels scans, split again
        whenever a bead has moved ``near_gap / 2``. Speed only: any value selects exactly
        the contacts of a scan of the whole list, so the results are the same bit for bit
        (``inf`` scans the whole list). Default ``skin / 8`` (measured in
        ``docs/benchmarks/dem.rst``).
    resort : bool, optional
        Re-sort the beads by neighbour-list cell at every list build (the first one
        included), for memory locality as the beads mix; the arrays (``x``, ``v``, the
        contacts' bead indices, ...) are then in the engine's current order, and
        :attr:`order` maps it to the scene's. Default: the checkpoint's with ``state``
        (False for one written before the option), else False. :func:`simulate` re-sorts
        by default and writes everything in the scene's order.

    Attributes
    ----------
    x, v, w, f, tq : ndarray
        Positions [m], velocities [m s-1], angular velocities [rad s-1] (shape (0, 3)
        without friction), contact forces [N] and torques [N m] of the last step.
    step_index : int
        Steps taken since the scene's start.
    order : ndarray
        (N,) int64: the engine's bead k is the scene's bead ``order[k]`` (``arange(N)``
        unless ``resort``); kept in the checkpoint (``bead_order``).
    n_chunks : int
        Work chunks of the pair loop (:func:`chunk_count`; from the checkpoint when
        resuming): the run's, so that its bits do not depend on the threads or the machine.
    beads, params, nlist, pstate, chunking, pair_scratch, drum_state, walls : NamedTuple
        The state as the kernels take it, in named groups (``granflow.dem._state``); the
        array attributes above (and ``hist``, ``touch``, ``drum_hist``, ...) are their
        fields, and assigning one replaces the field.

    Examples
    --------
    >>> import numpy as np
    >>> from granflow.dem import Scene
    >>> s = Scene([[0, 0, 0], [0.0031, 0, 0]], 0.0015,
    ...           velocities=[[0.05, 0, 0], [-0.05, 0, 0]], gravity=(0, 0, 0))
    >>> e = Engine(s)
    >>> e.step(1000)
    >>> bool(e.v[0, 0] < 0)   # rebounded
    True
    """

    # the fields of the kernels' groups, as attributes
    x = field("beads", "x")
    v = field("beads", "v")
    w = field("beads", "w")
    vp = field("beads", "vp")
    wp = field("beads", "wp")
    f = field("beads", "f")
    tq = field("beads", "tq")
    x_ref = field("beads", "x_ref")
    rad = field("beads", "rad")
    mass = field("beads", "mass")
    inv_m = field("beads", "inv_m")
    inv_i = field("beads", "inv_i")
    dt = field("params", "dt")
    g = field("params", "g")
    period = field("params", "period")
    coef_bb = field("params", "coef")
    no_tension = field("params", "no_tension")
    fric_pairs = field("params", "fric_pairs")
    start = field("nlist", "start")
    owner = field("nlist", "owner")
    nbr_u = field("nlist", "nbr")
    hist = field("pstate", "hist")
    fpair = field("pstate", "fpair")
    touch = field("pstate", "touch")
    chunks = field("chunking", "bounds")
    spill_off = field("chunking", "spill_off")
    spill_f = field("chunking", "spill_f")
    spill_t = field("chunking", "spill_t")
    drum_radius = field("drum_state", "radius")
    coef_drum = field("drum_state", "coef")
    drum_hist = field("drum_state", "hist")
    drum_touch = field("drum_state", "touch")
    drum_force = field("drum_state", "force")
    wall_p = field("walls", "p")
    wall_n = field("walls", "n")
    coef_walls = field("walls", "coef")
    wall_hist = field("walls", "hist")
    wall_touch = field("walls", "touch")
    wall_force = field("walls", "force")

    def __init__(
        self,
        scene: Scene,
        dt: float | None = None,
        *,
        skin: float | None = None,
        state: dict | None = None,
        threads: int | None = None,
        dt_limit: str = "packing",
        resort: bool | None = None,
        near_gap: float | None = None,
    ):
        if not isinstance(scene, Scene):
            raise TypeError(f"scene must be a granflow Scene; got {type(scene).__name__}")
        self.scene = scene
        _threads.configure()  # (once per process, before numba's threads start)
        self.threads = _threads.check_threads(threads)
        dt = check_dt(scene, default_dt(scene) if dt is None else dt, dt_limit)
        self.dt_limit = dt_limit
        dmax = 2.0 * float(scene.radii.max())
        self.skin = 0.1 * dmax if skin is None else float(skin)
        if not (math.isfinite(self.skin) and self.skin > 0):
            raise ValueError(f"skin must be > 0 m; got {skin!r}")
        self._near_gap_given = near_gap
        self.near_gap = NEAR_GAP_OF_SKIN * self.skin if near_gap is None else float(near_gap)
        if not self.near_gap > 0:  # (inf allowed: the whole list)
            raise ValueError(f"near_gap must be > 0 m (or inf); got {near_gap!r}")
        n = scene.n_beads
        self.n = n
        rad = np.ascontiguousarray(scene.radii, dtype=np.float64)
        mass = np.ascontiguousarray(scene.masses)
        self.rot = scene.has_friction
        self.bead_friction = scene.material.friction > 0
        coef_bb, coef_drum, coef_walls = _coefficients(scene)
        self.params = Params(
            dt=float(dt),
            g=np.ascontiguousarray(scene.gravity, dtype=np.float64),
            period=float(scene.period) if scene.period else 0.0,
            coef=coef_bb,
            no_tension=bool(scene.no_tension),
            fric_pairs=bool(self.bead_friction and self.rot),
        )
        drum = scene.drum
        ramp = drum is not None and drum.rpm_final is not None
        nd = n if drum is not None else 0
        self.drum_state = DrumState(
            radius=float(drum.radius) if drum is not None else 0.0,
            rpm=float(drum.rpm) if drum is not None else 0.0,
            rpm_final=float(drum.rpm_final) if ramp else math.nan,
            ramp_steps=int(drum.ramp_steps) if ramp else 1,
            coef=coef_drum,
            hist=np.zeros((nd if self.rot else 0, 3)),
            touch=np.zeros(nd, np.uint8),
            force=np.zeros((nd, 3)),
            shell=np.zeros(0, np.uint32),
        )
        nw = len(scene.walls)
        self.walls = Walls(
            p=np.array([w.point for w in scene.walls], dtype=np.float64).reshape(nw, 3),
            n=np.array([w.normal for w in scene.walls], dtype=np.float64).reshape(nw, 3),
            coef=coef_walls,
            hist=np.zeros((n * nw if self.rot else 0, 3)),
            touch=np.zeros(n * nw, np.uint8),
            force=np.zeros((n * nw, 3)),
        )
        self.n_rebuilds = 0
        self.n_chunks = chunk_count(n)
        self.order = np.arange(n, dtype=np.int64)
        if state is not None:
            saved = state.get("resort")
            self.resort = bool(saved) if resort is None else bool(resort)
            order = state.get("bead_order")
            if order is not None:  # the beads were re-sorted: the state is in this order
                self.order = np.ascontiguousarray(order, dtype=np.int64)
                if not np.array_equal(np.sort(self.order), np.arange(n)):
                    raise ValueError(f"checkpoint's bead_order is not a permutation of {n} beads")
                rad = _same_flags(rad[self.order], rad)
                mass = _same_flags(mass[self.order], mass)
            self.beads = Beads(
                *(np.zeros((0, 3)),) * 8,
                rad=rad,
                mass=mass,
                inv_m=1.0 / mass,
                inv_i=1.0 / (0.4 * mass * rad**2),
            )
            self._load(state)
            return
        self.resort = bool(resort)
        self.step_index = 0
        x = np.array(scene.positions, dtype=np.float64)
        v = np.array(scene.velocities, dtype=np.float64)
        w = np.array(scene.angular_velocities, dtype=np.float64) if self.rot else np.zeros((0, 3))
        self.beads = Beads(
            x=x,
            v=v,
            w=w,
            vp=v.copy(),
            wp=w.copy(),
            f=np.zeros((n, 3)),
            tq=np.zeros((n, 3)) if self.rot else np.zeros((0, 3)),
            x_ref=x.copy(),
            rad=rad,
            mass=mass,
            inv_m=1.0 / mass,
            inv_i=1.0 / (0.4 * mass * rad**2),
        )
        self.nbr = np.zeros(0, np.int64)
        self._alloc_pair_buffers(np.zeros(n + 1, np.int64), np.zeros((0, 3)), np.zeros(0, np.uint8))
        self._rebuild()
        self._mark_initial_contacts()
        self._pairs()
        self._finish(kick=False)

    def _mark_initial_contacts(self):
        """Flag contacts that exist at the start as ongoing (no first-step dashpot weight)."""
        k = np.arange(self.nbr.shape[0])
        i = self.owner.astype(np.int64)
        d = self.x[self.nbr] - self.x[i]
        if self.period > 0.0:
            d[:, 1] -= self.period * np.floor(d[:, 1] / self.period + 0.5)
        overlap = self.rad[i] + self.rad[self.nbr] - np.linalg.norm(d, axis=1) > 0
        self.touch[k[overlap]] = 1
        if self.scene.drum is not None:
            r = np.hypot(self.x[:, 0], self.x[:, 2])
            self.drum_touch[:] = r + self.rad > self.drum_radius
        for wk in range(len(self.scene.walls)):
            dist = (self.x - self.wall_p[wk]) @ self.wall_n[wk]
            self.wall_touch[wk :: len(self.scene.walls)] = (dist < self.rad) & (dist > 0)

    # ------------------------------------------------------------------ state
    @property
    def time(self) -> float:
        """Simulated time [s] (``step_index * dt``)."""
        return self.step_index * self.dt

    def state(self) -> dict:
        """The complete integrator state (a checkpoint): resuming from it is bit-exact."""
        st = {name: np.array(getattr(self, name)) for name in _STATE_ARRAYS}
        st.update(
            step=int(self.step_index),
            time=float(self.time),
            dt=float(self.dt),
            skin=float(self.skin),
            n_rebuilds=int(self.n_rebuilds),
            n_chunks=int(self.n_chunks),
            dt_limit=str(self.dt_limit),
            resort=bool(self.resort),
        )
        if self.resort or not RO.is_identity(self.order):
            st["bead_order"] = self.order.copy()
        return st

    def _load(self, state: dict):
        missing = [k for k in (*_STATE_ARRAYS, "step") if k not in state]
        if missing:
            raise ValueError(
                f"checkpoint lacks {missing}; it was not written by granflow.dem.Engine"
            )
        arrays = {name: np.ascontiguousarray(state[name]) for name in _STATE_ARRAYS}
        for name in ("x", "v", "w", "f", "tq", "x_ref", "hist", "drum_hist", "wall_hist"):
            arrays[name] = np.ascontiguousarray(arrays[name], dtype=np.float64)
        for name in ("start", "nbr"):
            arrays[name] = np.ascontiguousarray(arrays[name], dtype=np.int64)
        if arrays["x"].shape != (self.n, 3):
            raise ValueError(f"checkpoint has {arrays['x'].shape[0]} beads; the scene has {self.n}")
        self.beads = self.beads._replace(
            x=arrays["x"],
            v=arrays["v"],
            w=arrays["w"],
            f=arrays["f"],
            tq=arrays["tq"],
            x_ref=arrays["x_ref"],
            vp=np.empty_like(arrays["v"]),
            wp=np.empty_like(arrays["w"]),
        )  # (set by the next drift)
        self.drum_state = self.drum_state._replace(
            hist=arrays["drum_hist"], touch=arrays["drum_touch"]
        )
        self.walls = self.walls._replace(hist=arrays["wall_hist"], touch=arrays["wall_touch"])
        self.step_index = int(state["step"])
        self.skin = float(state.get("skin", self.skin))
        if self._near_gap_given is None:  # the default of the run's skin
            self.near_gap = NEAR_GAP_OF_SKIN * self.skin
        self.n_rebuilds = int(state.get("n_rebuilds", 0))
        # the run's chunk count (the bits of its sums); a checkpoint without one was cut by
        # the thread pool size of the machine that wrote it
        nc = state.get("n_chunks")
        self.n_chunks = _legacy_chunk_count(self.n) if nc is None else int(nc)
        if not 1 <= self.n_chunks <= max(1, self.n):
            raise ValueError(f"checkpoint has n_chunks = {nc!r}; expected 1..{self.n}")
        self.nbr = arrays["nbr"]
        self._alloc_pair_buffers(arrays["start"], arrays["hist"], arrays["touch"])

    def _alloc_pair_buffers(self, start, hist, touch):
        """The groups that follow the neighbour list (``self.nbr``, CSR ``start``), with the
        entries' springs ``hist`` and flags ``touch``: list, contact state, chunks, scratch."""
        m = self.nbr.shape[0]
        n = self.n
        fric = self.fric_pairs
        if hist.shape[0] != m:
            hist = np.zeros((m if fric else 0, 3))
        self.pstate = PairState(hist=hist, fpair=np.zeros((m, 3)), touch=touch)
        # the kernels index with unsigned integers (no negative-index wraparound code)
        if max(n, m) >= 2**32:
            raise ValueError(
                f"{n} beads / {m} neighbour pairs: the pair kernels index "
                "with 32-bit unsigned integers (at most 4 294 967 295)"
            )
        self.nlist = NeighbourList(
            start=start,
            owner=np.repeat(np.arange(n, dtype=np.uint32), np.diff(start)),
            nbr=self.nbr.astype(np.uint32),
        )
        # scratch of the pair kernels: selected entries, their squared distance (row 0) and,
        # when frictional, the per-contact results (rows 1-9; see pairs_frictional); the
        # rows are distinct 1-D arrays to the kernels
        rows = np.empty((10 if fric else 1, m))
        empty = np.empty(0)
        self.pair_scratch = PairScratch(
            np.empty(m, np.uint32),
            *rows,
            *((empty,) * (10 - rows.shape[0])),
            otc=np.empty(m if fric else 0, np.uint8),
        )
        # fixed chunks of beads with equal entry counts: the unit of parallel work (their
        # number is the run's, independent of the thread count and the machine)
        nchunk = max(1, min(self.n_chunks, n))
        targets = np.linspace(0, m, nchunk + 1)
        chunks = np.searchsorted(start, targets, side="left").astype(np.int64)
        chunks[0], chunks[-1] = 0, n
        chunks = np.maximum.accumulate(chunks)
        # each chunk's spill: the second beads of its entries beyond its own beads
        spill = np.zeros(nchunk + 1, np.int64)
        for c in range(nchunk):
            row = self.nbr[start[chunks[c]] : start[chunks[c + 1]]]
            top = int(row.max()) if row.size else -1
            spill[c + 1] = max(0, top - int(chunks[c + 1]) + 1)
        spill_off = np.cumsum(spill)
        if self.drum_radius > 0.0:  # (x: where the list is valid, for the next skin/2 and more)
            shell = K.drum_shell(self.x, self.rad, self.drum_radius, self.skin, self.drum_touch)
            self.drum_state = self.drum_state._replace(shell=shell)
        self.chunking = Chunks(
            bounds=chunks,
            spill_off=spill_off,
            spill_f=np.zeros((int(spill_off[-1]), 3)),
            spill_t=np.zeros((int(spill_off[-1]) if fric else 0, 3)),
        )
        # (filled by _split before any pair kernel runs on this list)
        self.near = NearList(
            k=np.empty(m, np.uint32),
            i=np.empty(m, np.uint32),
            j=np.empty(m, np.uint32),
            end=np.zeros(nchunk, np.int64),
            gap=self.near_gap,
        )

    # ------------------------------------------------------------------ kernels
    def _rebuild(self):
        if self.period > 0.0:
            self.x[:, 1] -= self.period * np.floor(self.x[:, 1] / self.period)
        perm = None
        if self.resort:
            perm, cells = NB.cell_sort(self.x, self.rad, self.skin, self.period)
            if RO.is_identity(perm):
                perm = None
            else:
                self._permute(perm)
            start, nbr = NB.sorted_list(self.x, self.rad, self.skin, self.period, cells)
        else:
            start, nbr = NB.build_list(self.x, self.rad, self.skin, self.period)
        m = nbr.shape[0]
        touch = np.zeros(m, np.uint8)
        fric = self.fric_pairs
        hist = np.zeros((m if fric else 0, 3))
        old_hist = self.hist
        if not fric:  # no springs, but the contact flags (dashpot onset/separation) carry over
            old_hist, hist = np.zeros((self.nbr.shape[0], 0)), np.zeros((m, 0))
        if perm is None:
            NB.carry_history(self.start, self.nbr, old_hist, self.touch, start, nbr, hist, touch)
        else:
            RO.carry_history_permuted(
                self.start, self.nbr, old_hist, self.touch, perm, start, nbr, hist, touch
            )
        if not fric:
            hist = np.zeros((0, 3))
        self.nbr = nbr
        self._alloc_pair_buffers(start, hist, touch)
        if perm is None:  # (else set by the gather)
            self.x_ref = self.x.copy()
        self.n_rebuilds += 1

    def _permute(self, perm: np.ndarray) -> None:
        """Put the beads in the order ``perm`` (the old index of each new bead): every
        per-bead array and the drum's and walls' per-bead contacts; :attr:`order` follows.
        The list's entries are carried over by :meth:`_rebuild`, which sets ``x_ref``."""
        beads = Beads(*(np.empty_like(a) for a in self.beads))
        RO.gather_beads(perm, self.beads, beads)
        for new, was in zip(beads, self.beads, strict=True):
            # the same flags as before (the scene's radii are read-only): the same types
            # to the kernels, which a new one would compile or load again (~85 ms on the
            # scaled drum, once per process)
            if not was.flags.writeable:
                new.flags.writeable = False
        old = self._contact_arrays()
        contacts = tuple(np.empty_like(a) for a in old)
        nw = max(1, len(self.scene.walls))
        for k, (a, out) in enumerate(zip(old, contacts, strict=True)):
            per = 1 if k < 3 else nw  # (the drum's, then the walls': slot i * W + wall)
            (RO.gather_flags if a.ndim == 1 else RO.gather_rows)(a, perm, per, out)
        self.beads = beads
        dh, dt_, df, wh, wt, wf = contacts
        self.drum_state = self.drum_state._replace(hist=dh, touch=dt_, force=df)
        self.walls = self.walls._replace(hist=wh, touch=wt, force=wf)
        self.order = self.order[perm]

    def _contact_arrays(self) -> tuple:
        """The per-bead contact state of the drum and the flat walls (re-sorted with the beads)."""
        d, w = self.drum_state, self.walls
        return d.hist, d.touch, d.force, w.hist, w.touch, w.force

    def _split(self):
        """Make the near list from the list, the positions and the flags now."""
        K.split_near(self.beads, self.params, self.nlist, self.pstate, self.chunking, self.near)

    def _pairs(self, store: bool = True, split: bool = True):
        """Pair forces; ``store``: also the per-contact forces (for :meth:`contacts`);
        ``split``: make the near list first (False: it is valid, a benchmark's repeats)."""
        if split:
            self._split()
        kernel = K.pairs_frictional if self.fric_pairs else K.pairs_frictionless
        kernel(
            self.beads,
            self.params,
            self.nlist,
            self.near,
            self.pstate,
            self.chunking,
            self.pair_scratch,
            store,
        )

    def _omega(self, step: int) -> float:
        return self.scene.drum.omega_at(step) if self.scene.drum is not None else 0.0

    def _finish(self, kick: bool, drift_next: bool = False) -> float:
        """Forces, kick; with ``drift_next`` also the next step's drift (returns its d2)."""
        return K.finish(
            self.beads,
            self.params,
            self.chunking,
            self.drum_state,
            self.walls,
            self._omega(self.step_index),
            kick,
            drift_next,
        )[0]

    def step(self, n_steps: int = 1) -> None:
        """Advance ``n_steps`` velocity-Verlet steps."""
        import numba

        old = numba.get_num_threads()
        threads = self.threads
        if threads is None:
            threads = 1 if self.n < AUTO_SERIAL_BELOW else old
        numba.set_num_threads(threads)
        try:
            self._step(int(n_steps))
        finally:
            numba.set_num_threads(old)

    def _step(self, n_steps: int) -> None:
        half_skin2 = (0.5 * self.skin) ** 2
        if n_steps <= 0:
            return
        d2 = K.drift(self.beads, self.params)
        done = 0
        # the near list of the positions and flags now (the caller may have changed them)
        split_due = True
        moved = 0.0
        while done < n_steps:
            # (the drift of the next step is done: above for the first, else by advance)
            if not d2 <= half_skin2:
                step = self.step_index + 1
                if d2 != d2:  # NaN
                    raise UnstableRunError(
                        f"the run became unstable at step {step} (t = {step * self.dt:.6g} s): "
                        f"positions are NaN; lower dt (now {self.dt:.4g} s)"
                    )
                if not math.isfinite(d2):
                    raise UnstableRunError(
                        f"the run became unstable at step {step} (t = {step * self.dt:.6g} s): "
                        "positions are no longer finite. The time step "
                        f"{self.dt:.4g} s is too large for the contacts of this packing "
                        f"(packing limit {packing_limit(self.scene):.4g} s) or the scene's "
                        "speeds and gravity: lower dt"
                    )
                self._rebuild()
                d2 = 0.0
                split_due = True
            if split_due:
                self._split()
                split_due = False
                moved = 0.0
            # the steps until the next rebuild, in compiled code; per-contact forces are
            # stored in the last step of the call (where contacts() can read them)
            taken, d2, moved = K.advance(
                n_steps - done,
                self.step_index,
                half_skin2,
                d2,
                moved,
                self.beads,
                self.params,
                self.nlist,
                self.near,
                self.pstate,
                self.chunking,
                self.pair_scratch,
                self.drum_state,
                self.walls,
            )
            self.step_index += taken
            done += taken

    # ------------------------------------------------------------------ observation
    def wrapped_positions(self) -> np.ndarray:
        """Positions with y wrapped into [0, period)."""
        x = self.x.copy()
        if self.period > 0.0:
            x[:, 1] -= self.period * np.floor(x[:, 1] / self.period)
        return x

    def angular_velocities(self) -> np.ndarray:
        return self.w.copy() if self.rot else np.zeros((self.n, 3))

    def contacts(self):
        """Contacts of the last step: (pairs (M,2), force on first (M,3), branch (M,3)).

        Includes pairs whose contact ended in this step (their dashpot's last share), so
        that the force per bead is exactly the sum of the listed forces.
        """
        k = np.flatnonzero(self.touch)
        i = self.owner[k].astype(np.int64)
        j = self.nbr[k]
        branch = self.x[i] - self.x[j]
        if self.period > 0.0:
            branch[:, 1] -= self.period * np.floor(branch[:, 1] / self.period + 0.5)
        return np.column_stack([i, j]).astype(np.int64), self.fpair[k].copy(), branch

    def wall_contacts(self):
        """Bead-wall contacts: (bead (K,), wall (K,) -1 = drum, force on bead, x_bead - contact point)."""
        beads, ids, forces, branches = [], [], [], []
        if self.scene.drum is not None:
            b = np.flatnonzero(self.drum_touch)
            xb = self.x[b]
            r = np.hypot(xb[:, 0], xb[:, 2])
            br = np.zeros((b.size, 3))
            fac = 1.0 - self.drum_radius / r
            br[:, 0] = fac * xb[:, 0]
            br[:, 2] = fac * xb[:, 2]
            beads.append(b)
            ids.append(np.full(b.size, -1))
            forces.append(self.drum_force[b])
            branches.append(br)
        nw = len(self.scene.walls)
        if nw:
            slots = np.flatnonzero(self.wall_touch)
            b, k = slots // nw, slots % nw
            dist = np.einsum("ij,ij->i", self.x[b] - self.wall_p[k], self.wall_n[k])
            beads.append(b)
            ids.append(k)
            forces.append(self.wall_force[slots])
            branches.append(dist[:, None] * self.wall_n[k])
        if not beads:
            return (
                np.zeros(0, np.int64),
                np.zeros(0, np.int64),
                np.zeros((0, 3)),
                np.zeros((0, 3)),
            )
        return (
            np.concatenate(beads).astype(np.int64),
            np.concatenate(ids).astype(np.int64),
            np.concatenate(forces),
            np.concatenate(branches),
        )

    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy [J]."""
        ke = 0.5 * float(np.sum(self.mass * np.einsum("ij,ij->i", self.v, self.v)))
        if self.rot:
            inertia = 0.4 * self.mass * self.rad**2
            ke += 0.5 * float(np.sum(inertia * np.einsum("ij,ij->i", self.w, self.w)))
        return ke

    def potential_energy(self) -> float:
        """Gravitational plus elastic (normal and tangential springs) energy [J]."""
        pe = -float(np.sum(self.mass * (self.x @ self.g)))
        k = np.flatnonzero(self.touch == 1)
        if k.size:
            i = self.owner[k].astype(np.int64)
            j = self.nbr[k]
            d = self.x[j] - self.x[i]
            if self.period > 0.0:
                d[:, 1] -= self.period * np.floor(d[:, 1] / self.period + 0.5)
            delta = self.rad[i] + self.rad[j] - np.linalg.norm(d, axis=1)
            meff = self.mass[i] * self.mass[j] / (self.mass[i] + self.mass[j])
            pe += 0.5 * float(np.sum(meff * self.coef_bb[0] * np.clip(delta, 0, None) ** 2))
            if self.hist.shape[0]:
                h2 = np.einsum("ij,ij->i", self.hist[k], self.hist[k])
                pe += 0.5 * float(np.sum(2.0 / 7.0 * meff * self.coef_bb[2] * h2))
        return pe

    def observables(self) -> dict:
        """Snapshot observables (names of ``/observables``)."""
        xw = self.wrapped_positions()
        z = xw[:, 2]
        if self.scene.drum is not None and (self.drum_touch == 1).any():
            shoulder = float(z[self.drum_touch == 1].max())
        else:
            shoulder = math.nan
        com = (self.mass[:, None] * xw).sum(0) / self.mass.sum()
        obs = dict(
            kinetic_energy=self.kinetic_energy(),
            contact_count=int(np.count_nonzero(self.touch)),
            wall_contact_count=int(
                np.count_nonzero(self.drum_touch) + np.count_nonzero(self.wall_touch)
            ),
            head=float(z.max()),
            shoulder=shoulder,
            centre_of_mass=com,
        )
        if self.scene.drum is not None:
            obs[OUTSIDE_DRUM] = self.outside_drum()
        return obs

    def outside_drum(self) -> int:
        """Beads wholly outside the drum, or not finite (0 without a drum)."""
        if self.scene.drum is None:
            return 0
        r = np.hypot(self.x[:, 0], self.x[:, 2])
        return int(np.count_nonzero(~(r - self.rad <= self.drum_radius)))  # NaN counts


# ---------------------------------------------------------------------- simulate
@dataclasses.dataclass(frozen=True)
class SimulationResult:
    """What :func:`simulate` did.

    Attributes
    ----------
    path : pathlib.Path
        The trajectory.
    n_frames : int
        Frames in the file.
    n_beads : int
    dt : float
        Time step [s].
    steps : int
        Total steps of the run (its last step).
    steps_run : int
        Steps taken by this call (fewer than ``steps`` after a resume).
    wall_time : float
        Seconds this call took.
    particle_steps_per_second : float
        ``n_beads * steps_run / wall_time`` (stepping and writing).
    n_rebuilds : int
        Neighbour-list rebuilds so far.
    """

    path: pathlib.Path
    n_frames: int
    n_beads: int
    dt: float
    steps: int
    steps_run: int
    wall_time: float
    particle_steps_per_second: float
    n_rebuilds: int

    def __str__(self) -> str:
        return (
            f"{self.path}: {self.n_frames} frames, {self.n_beads} beads, {self.steps} steps "
            f"of {self.dt:.4g} s ({self.steps_run} this call, {self.wall_time:.1f} s, "
            f"{self.particle_steps_per_second:.3g} particle-steps/s)"
        )


def _parameters(scene: Scene, dt: float, snapshot_every: int, skin: float) -> dict:
    p = {
        "bead_diameter": float(np.median(2.0 * scene.radii)),
        "particle_density": scene.material.density,
        "period": scene.period,
        "gravity": np.asarray(scene.gravity, dtype=float),
        "dt": dt,
        "snapshot_every": int(snapshot_every),
        "skin": skin,
        "n_beads": scene.n_beads,
        "friction": scene.material.friction,
        "restitution_normal": scene.material.restitution_normal,
        "restitution_tangential": scene.material.restitution_tangential,
        "contact_duration": scene.material.contact_duration,
        "no_tension": bool(scene.no_tension),
    }
    if scene.drum is not None:
        p.update(
            drum_radius=scene.drum.radius,
            drum_rpm=scene.drum.rpm,
            drum_friction=scene.drum.material.friction,
            drum_restitution_normal=scene.drum.material.restitution_normal,
            drum_restitution_tangential=scene.drum.material.restitution_tangential,
            drum_contact_duration=scene.drum.material.contact_duration,
        )
        if scene.drum.rpm_final is not None:
            p.update(drum_rpm_final=scene.drum.rpm_final, drum_ramp_steps=scene.drum.ramp_steps)
    return p


def cell_order(scene: Scene, skin: float | None = None) -> np.ndarray:
    """Bead indices sorted by neighbour-list cell (x, then y, then z).

    :func:`simulate` steps the beads in this order, so that beads close in space are close
    in memory (measured +5 % on the scaled drum, more on larger scenes), re-sorts them by
    the same cells at every neighbour-list rebuild (``Engine(resort=True)``), and writes
    every frame back in the scene's order.
    """
    rmax = float(scene.radii.max())
    cutoff = 2.0 * rmax + (0.2 * rmax if skin is None else float(skin))
    _, _, _, _, beads = NB.build_cells(
        np.ascontiguousarray(scene.positions), cutoff, float(scene.period or 0.0)
    )
    return np.asarray(beads, dtype=np.int64)


def _permuted(scene: Scene, order: np.ndarray) -> Scene:
    return scene.replace(
        positions=scene.positions[order],
        radii=scene.radii[order],
        velocities=scene.velocities[order],
        angular_velocities=scene.angular_velocities[order],
    )


def _unsort(a: np.ndarray, order: np.ndarray) -> np.ndarray:
    out = np.empty_like(a)
    out[order] = a
    return out


def _append(writer, engine: Engine, base: np.ndarray) -> None:
    """One frame and the checkpoint, in the scene's bead order (the engine was built from
    the scene permuted by ``base`` and has re-sorted it since by ``engine.order``)."""
    order = base[engine.order]
    bad = ~(np.isfinite(engine.x).all(axis=1) & np.isfinite(engine.v).all(axis=1))
    if bad.any():
        raise UnstableRunError(
            f"{writer.path}: the run became unstable before step {engine.step_index} (t = "
            f"{engine.time:.6g} s): {int(bad.sum())} beads have non-finite positions or "
            f"velocities; dt = {engine.dt:.4g} s is too large for this scene (packing limit "
            f"{packing_limit(engine.scene):.4g} s) or its speeds and gravity are: lower them; "
            f"the file holds the {writer.n_frames} frames before"
        )
    pairs, pf, pb = engine.contacts()
    pairs = order[pairs]
    flip = pairs[:, 0] > pairs[:, 1]  # keep alpha < beta: swap, and turn force and branch
    pairs[flip] = pairs[flip][:, ::-1]
    pf[flip] *= -1.0
    pb[flip] *= -1.0
    rank = np.lexsort((pairs[:, 1], pairs[:, 0]))  # canonical order: by alpha, then beta
    pairs, pf, pb = pairs[rank], pf[rank], pb[rank]
    wb, wid, wf, wbr = engine.wall_contacts()
    wb = order[wb]
    rank = np.lexsort((wid, wb))
    wb, wid, wf, wbr = wb[rank], wid[rank], wf[rank], wbr[rank]
    obs = engine.observables()
    outside = obs.get(OUTSIDE_DRUM, 0)
    names = writer.observable_names
    if names is not None and OUTSIDE_DRUM not in names:
        obs.pop(OUTSIDE_DRUM, None)  # resuming a run begun before the count was recorded
    writer.append(
        engine.step_index,
        engine.time,
        position=_unsort(engine.wrapped_positions(), order),
        velocity=_unsort(engine.v, order),
        force=_unsort(engine.f, order),
        angular_velocity=_unsort(engine.w, order) if engine.rot else None,
        pairs=pairs,
        pair_force=pf,
        pair_branch=pb,
        wall_bead=wb,
        wall_id=wid,
        wall_force=wf,
        wall_branch=wbr,
        observables=obs,
    )
    state = engine.state()
    state["order"] = base  # (the engine's own permutation since: "bead_order")
    writer.write_checkpoint(state)
    _check_escaped(writer, engine, outside)


#: a run planned beyond this many steps is announced with its estimated time
MANY_STEPS = 10**8
#: particle-steps per second assumed for that estimate (a typical laptop rate)
_ASSUMED_RATE = 1e7


def _check_escaped(writer, engine: Engine, outside: int) -> None:
    """Warn once per run when ``outside`` beads have left the drum (the integration blew
    up); every frame records their count (observable ``beads_outside_drum``)."""
    if engine.scene.drum is None or getattr(writer, "_warned_escaped", False):
        return
    if outside:
        writer._warned_escaped = True
        from granflow.errors import EscapedBeadsWarning

        warnings.warn(
            f"{writer.path}: {outside} of {engine.n} beads are outside the drum at step "
            f"{engine.step_index} (t = {engine.time:.6g} s): the integration is unstable "
            f"(dt = {engine.dt:.4g} s, stability limit {stability_limit(engine.scene):.4g} "
            "s) or the scene drives beads through the wall. Fix: lower dt, or the speeds "
            "and gravity of the scene",
            EscapedBeadsWarning,
            stacklevel=3,
        )


#: Froude number above which a drum run is warned (the bed centrifuges)
CENTRIFUGE_FROUDE = 1.0


def _check_froude(scene: Scene, path) -> None:
    """Warn when the drum turns fast enough to centrifuge the bed (Froude number > 1)."""
    fr = scene.froude
    if fr > CENTRIFUGE_FROUDE:
        from granflow.errors import CentrifugeWarning

        warnings.warn(
            f"{path}: the drum's Froude number omega^2 R / g = {fr:.3g} is above 1 (rpm "
            f"{scene.drum.rpm:g}, R = {scene.drum.radius:g} m): the wall can hold beads "
            "against gravity all the way round; the bed slips, cataracts or centrifuges "
            "into a ring (measured: docs/stability.rst). The run is valid, but it has no "
            "flowing layer (the flow features refuse it); for one, turn the drum below "
            f"{_rpm_at_froude(scene, 1.0):.4g} rpm",
            CentrifugeWarning,
            stacklevel=3,
        )


def _rpm_at_froude(scene: Scene, fr: float) -> float:
    g = float(np.linalg.norm(scene.gravity))
    return math.sqrt(fr * g / scene.drum.radius) * 60.0 / (2.0 * math.pi)


#: what ``simulate``'s ``sort_beads`` may be: re-sort at rebuilds, sort once, never
SORT_BEADS = (True, "start", False)


def simulate(
    scene: Scene | None,
    path,
    duration: float = 1.0,
    dt: float | None = None,
    snapshot_every: int = 10_000,
    *,
    resume: bool = False,
    progress: bool = True,
    threads: int | None = None,
    skin: float | None = None,
    overwrite: bool = False,
    compression=None,
    sort_beads: bool | str = True,
    dt_limit: str = "packing",
) -> SimulationResult:
    """Run a scene and write its H5MD trajectory (layout: ``docs/h5md.rst``).

    Frames are written at step 0, every ``snapshot_every`` steps, and at the last step;
    after each frame the complete integrator state is stored (``/granflow/checkpoint``),
    so a killed run can be continued with ``resume=True`` and gives the same trajectory as
    an uninterrupted one, bit for bit.

    Parameters
    ----------
    scene : Scene or None
        The scene; ignored (may be None) with ``resume=True``, which uses the file's.
    path : str or path-like
        Output file (``.h5``).
    duration : float
        Simulated time of the whole run [s], from the scene's start (with ``resume``, the
        total to reach, not the extra time).
    dt : float, optional
        Time step [s]; default ``tc_min / 50``. Refused above the stability limit of a
        packing, :func:`packing_limit` (:class:`TimeStepError`); warned below tc/20
        (:class:`TimeStepWarning`). Ignored with ``resume`` (the file's dt is used).
    snapshot_every : int
        Steps between frames (with ``resume``, the run's own value is used).
    resume : bool
        Continue the run in ``path`` from its last checkpoint.
    progress : bool
        Show a progress bar (tqdm) with simulated time, ETA and particle-steps/s.
    threads : int, optional
        numba threads for this run (default: numba's current setting). Results do not
        depend on it, nor on ``NUMBA_NUM_THREADS`` (the run's chunk count, kept in the
        checkpoint; at most :data:`MAX_CHUNKS` threads share the pair loop).
    skin : float, optional
        Verlet skin [m] (default 0.1 bead diameter).
    overwrite : bool
        Replace an existing file.
    compression : optional
        The writer's compression choice (default: the writer's).
    dt_limit : {"packing", "contact"}
        ``"contact"`` accepts dt up to the one-contact :func:`stability_limit` (isolated
        contacts only; a packing blows up there). Kept in the checkpoint for ``resume``.
    sort_beads : bool or "start"
        Step the beads in cell order (:func:`cell_order`) for memory locality: True
        (default) sorts them at the start and again at every neighbour-list rebuild
        (``Engine(resort=True)``: the beads mix as the drum turns, and a mixed order costs
        up to 3x at 65 000 beads; docs/benchmarks/dem.rst, *Scale*), ``"start"`` only at
        the start, False never. Frames, contact lists, observables and checkpoints are in
        the scene's order either way; the bits of the run depend on the choice (sums in
        another order: round-off), kept in the checkpoint for ``resume``.

    Returns
    -------
    SimulationResult

    Raises
    ------
    UnstableRunError
        (a :class:`TimeStepError` and a ``FloatingPointError``) When the integration blows
        up; the file keeps every frame before.

    Examples
    --------
    >>> import granflow as gf, tempfile, os
    >>> scene = gf.Scene.drum(rpm=35, drum_diameter=0.03, drum_length=0.012, fill=0.3)
    >>> out = os.path.join(tempfile.mkdtemp(), "run.h5")
    >>> res = gf.simulate(scene, out, duration=0.002, snapshot_every=500, progress=False)
    >>> res.n_frames
    3
    """
    from granflow.h5md import TrajectoryWriter, run_annotations

    try:
        snapshot_every = int(snapshot_every)
    except (TypeError, ValueError):
        raise ValueError(
            f"snapshot_every must be a whole number of steps; got {snapshot_every!r}"
        ) from None
    if snapshot_every < 1:
        raise ValueError(f"snapshot_every must be >= 1 step; got {snapshot_every}")
    try:
        duration = float(duration)
    except (TypeError, ValueError):
        raise ValueError(f"duration must be a number of seconds; got {duration!r}") from None
    if not (math.isfinite(duration) and duration >= 0):
        raise ValueError(f"duration must be >= 0 s; got {duration!r}")
    path = pathlib.Path(path)
    t0 = _time.perf_counter()
    threads = _threads.check_threads(threads)
    if resume:
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no run to resume (file not found)")
        with run_annotations(duration=duration):  # the total this run is now meant to reach
            writer = TrajectoryWriter.resume(path)
        try:
            scene = Scene.from_json(writer.scene_json)
            state = writer.checkpoint
            order = np.asarray(state.get("order", np.arange(scene.n_beads)), dtype=np.int64)
            # (a run from before dt_limit was checked against the one-contact limit)
            limit = state.get("dt_limit", "contact")
            engine = Engine(
                _permuted(scene, order),
                float(state["dt"]),
                state=state,
                threads=threads,
                dt_limit=limit if isinstance(limit, str) else limit.decode(),
            )
            params = getattr(writer, "parameters", None) or {}
            snapshot_every = int(params.get("snapshot_every", snapshot_every))
            return _run(engine, writer, duration, snapshot_every, progress, t0, order)
        finally:
            writer.close()
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a granflow Scene; got {type(scene).__name__}")
    _check_froude(scene, path)
    if isinstance(sort_beads, str) and sort_beads != "start":
        raise ValueError(f"sort_beads must be one of {SORT_BEADS}; got {sort_beads!r}")
    resort = not isinstance(sort_beads, str) and bool(sort_beads)
    order = cell_order(scene, skin) if sort_beads else np.arange(scene.n_beads, dtype=np.int64)
    engine = Engine(
        _permuted(scene, order),
        dt,
        skin=skin,
        threads=threads,
        dt_limit=dt_limit,
        resort=resort,
    )
    # box edges: the drum's x and z extent and the period (else the beads' extent per frame)
    box = None
    if scene.drum is not None and scene.period is not None:
        box = [scene.drum.diameter, scene.period, scene.drum.diameter]
    kwargs = {} if compression is None else {"compression": compression}
    # the duration is recorded so that a bare `granflow simulate --resume` knows the total
    with run_annotations(duration=duration):
        writer = TrajectoryWriter(
            path,
            radius=scene.radii,
            mass=scene.masses,
            species=np.zeros(engine.n, np.int32),
            scene_json=scene.to_json(),
            parameters=_parameters(scene, engine.dt, snapshot_every, engine.skin),
            period=scene.period,
            box_edges=box,
            angular_velocity=engine.rot,
            overwrite=overwrite,
            **kwargs,
        )
    try:
        _append(writer, engine, order)
        return _run(engine, writer, duration, snapshot_every, progress, t0, order)
    finally:
        writer.close()


def _run(
    engine: Engine,
    writer,
    duration: float,
    snapshot_every: int,
    progress: bool,
    t0: float,
    order: np.ndarray,
) -> SimulationResult:
    total = int(round(duration / engine.dt))
    first = engine.step_index
    todo = max(total - first, 0)
    if todo > MANY_STEPS:
        from granflow.errors import LongRunWarning

        hours = engine.n * todo / _ASSUMED_RATE / 3600
        warnings.warn(
            f"{writer.path}: the run plans {todo:.3g} steps (duration {duration:g} s / dt "
            f"{engine.dt:.3g} s) for {engine.n} beads: about {hours:.3g} h at "
            f"{_ASSUMED_RATE:.0e} particle-steps/s. If that is not meant, check the "
            "contact duration (dt follows it) or the duration",
            LongRunWarning,
            stacklevel=3,
        )
    bar = None
    if progress and todo:
        from tqdm.auto import tqdm

        bar = tqdm(
            total=todo * engine.dt,
            unit="s",
            unit_scale=False,
            desc="simulate",
            bar_format="{desc}: {percentage:3.0f}%|{bar}| t={n:.4f}/{total:.4f} s "
            "[{elapsed}<{remaining}{postfix}]",
            initial=0.0,
        )
    t_step = _time.perf_counter()
    chunk = 200
    try:
        while engine.step_index < total:
            to_snap = snapshot_every - engine.step_index % snapshot_every
            n = min(to_snap, total - engine.step_index, chunk)
            try:
                engine.step(n)
            except UnstableRunError as exc:
                raise UnstableRunError(
                    f"{writer.path}: {exc}; the file holds the {writer.n_frames} frames before"
                ) from None
            except (ValueError, OverflowError, MemoryError) as exc:
                # huge but finite positions break the neighbour grid ("negative dimensions
                # not allowed"): the run blew up; the file holds the frames before
                raise UnstableRunError(
                    f"{writer.path}: the run became unstable near step {engine.step_index} (t "
                    f"= {engine.time:.6g} s): {exc}. dt = {engine.dt:.4g} s is too large for "
                    f"this scene (packing limit {packing_limit(engine.scene):.4g} s) or its "
                    f"speeds and gravity are: lower them; the file holds the "
                    f"{writer.n_frames} frames before"
                ) from exc
            if engine.step_index % snapshot_every == 0 or engine.step_index == total:
                _append(writer, engine, order)
            if bar is not None:
                # from the integer step count: summing n * dt would overshoot the total
                bar.n = (engine.step_index - first) * engine.dt
                bar.refresh()
                el = _time.perf_counter() - t_step
                if el > 0:
                    rate = engine.n * (engine.step_index - first) / el
                    bar.set_postfix_str(f"{rate:.3g} particle-steps/s", refresh=False)
            # adapt the chunk to ~0.2 s of work (progress and snapshots stay exact)
            el = _time.perf_counter() - t_step
            done = engine.step_index - first
            if el > 0 and done:
                chunk = int(min(max(done / el * 0.2, 10), 100_000))
    finally:
        if bar is not None:
            bar.close()
    wall = _time.perf_counter() - t0
    steps_run = engine.step_index - first
    return SimulationResult(
        path=writer.path,
        n_frames=int(writer.n_frames),
        n_beads=engine.n,
        dt=engine.dt,
        steps=engine.step_index,
        steps_run=steps_run,
        wall_time=wall,
        particle_steps_per_second=engine.n * steps_run / wall if wall > 0 else math.nan,
        n_rebuilds=engine.n_rebuilds,
    )
