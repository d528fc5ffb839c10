"""Per-snapshot bin moments: extensive sums that pool exactly.

A bin's fields are ratios and regressions of sums over the particles (and contacts) in it.
:func:`frame_moments` computes those sums for one snapshot (numba kernels in
:mod:`granflow.fields._kernels`); :func:`moments_to_dataset` stacks them into an
``xarray.Dataset`` of ``moment_<name>`` variables. Every moment is extensive, so pooling
snapshots, runs or workers is a plain sum: the same answer as binning the concatenated
particles, in any order.

Particle coordinates enter relative to the centre of their bin (x, z) and relative to the
grid's ``y_centre`` (y, wrapped into ``[-period/2, period/2)`` when a period is given), so
the second moments keep full precision far from the origin. A particle belongs to the bin
``[x_lo, x_hi) x [z_lo, z_hi)`` holding its centre; particles outside the grid are not
counted. A sphere adds its exact overlap volume to every bin it overlaps, and a contact
adds its virial, weighted by the fraction of its branch segment inside, to every bin the
segment crosses (parts outside the grid are dropped, so the partition invariants hold
when the grid covers the particles).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import xarray as xr

from . import _kernels
from ._grid import Grid

__all__ = ["MOMENT_DIMS", "MOMENT_ATTRS", "frame_moments", "moments_to_dataset", "stack_moments"]

_S = ("x", "z")
_V = ("x", "z", "i")
_T = ("x", "z", "i", "j")

#: name -> dims of ``moment_<name>`` after the leading (time, ...) dims
MOMENT_DIMS: dict[str, tuple[str, ...]] = {
    "snapshots": _S,
    "count": _S,
    "position": _V,
    "position_position": _T,
    "mass": _S,
    "momentum": _V,
    "momentum_flux": _T,
    "velocity": _V,
    "velocity_position": _T,
    "velocity_velocity": _T,
    "volume": _S,
    "virial": _T,
}

#: name -> (units, long_name) of ``moment_<name>``
MOMENT_ATTRS: dict[str, tuple[str, str]] = {
    "snapshots": ("1", "number of snapshots pooled into the bin"),
    "count": ("1", "number of particle centres in the bin, summed over snapshots"),
    "position": ("m", "sum of positions relative to the bin centre"),
    "position_position": ("m2", "sum of outer products of positions relative to the bin centre"),
    "mass": ("kg", "sum of particle masses"),
    "momentum": ("kg m s-1", "sum of m v"),
    "momentum_flux": ("kg m2 s-2", "sum of m v_i v_j"),
    "velocity": ("m s-1", "sum of velocities (unweighted)"),
    "velocity_position": ("m2 s-1", "sum of v_i x_j, x relative to the bin centre"),
    "velocity_velocity": ("m2 s-2", "sum of v_i v_j (unweighted)"),
    "volume": ("m3", "sum of exact sphere-bin overlap volumes"),
    "virial": ("N m", "contact virial: sum of w f_i x_j over contacts crossing the bin"),
}

_INT_MOMENTS = ("snapshots", "count")


def _finite_sum(arr: np.ndarray) -> bool:
    with np.errstate(over="ignore", invalid="ignore"):
        return bool(np.isfinite(np.add.reduce(arr, axis=None)))


def _as_array(
    name: str, value: Any, shape_tail: tuple[int, ...], n: int | None, finite: bool = True
) -> np.ndarray:
    arr = np.asarray(value)
    ok = arr.ndim == 1 + len(shape_tail) and arr.shape[1:] == shape_tail
    if ok and n is not None:
        ok = arr.shape[0] == n
    if not ok:
        want = ("N" if n is None else str(n),) + tuple(str(s) for s in shape_tail)
        raise ValueError(
            f"frame_moments: {name} must have shape ({', '.join(want)}); received shape "
            f"{arr.shape}. Pass one row per {'contact' if 'pair' in name else 'particle'}."
        )
    if not np.issubdtype(arr.dtype, np.number):
        raise TypeError(f"frame_moments: {name} must be numeric; received dtype {arr.dtype}.")
    # one sum is NaN/inf if any entry is (or if it overflows: then the exact check decides)
    if finite and np.issubdtype(arr.dtype, np.floating) and arr.size and not _finite_sum(arr):
        bad = ~np.isfinite(arr.reshape(arr.shape[0], -1)).all(axis=1)
        if not bad.any():
            return arr
        raise ValueError(
            f"frame_moments: {name} has {int(bad.sum())} non-finite row(s) (NaN or inf), the "
            f"first at index {int(np.argmax(bad))}; a bin's sums would be NaN or the row would "
            "be dropped silently. Remove or repair those rows before binning."
        )
    return arr


def _positive(name: str, arr: np.ndarray) -> np.ndarray:
    if arr.size and not (arr > 0).all():
        k = int(np.argmax(~(arr > 0)))
        raise ValueError(
            f"frame_moments: {name} must be positive; received {float(arr[k])!r} at index {k}."
        )
    return arr


def frame_moments(
    grid: Grid,
    position: np.ndarray,
    velocity: np.ndarray | None,
    radius: np.ndarray | None,
    mass: np.ndarray | None,
    pairs: np.ndarray | None = None,
    pair_force: np.ndarray | None = None,
    pair_branch: np.ndarray | None = None,
    period: float | None = None,
    *,
    wall_bead: np.ndarray | None = None,
    wall_force: np.ndarray | None = None,
    wall_branch: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """The bin moments of one snapshot.

    Parameters
    ----------
    grid : Grid
        The (x, z) bin grid.
    position : (N, 3) array
        Particle centres (m).
    velocity : (N, 3) array or None
        Velocities (m s-1); None computes only positional moments.
    radius : (N,) array or None
        Radii (m); None gives no ``volume`` moment (no packing fraction).
    mass : (N,) array or None
        Masses (kg); None gives no ``mass``, ``momentum``, ``momentum_flux``.
    pairs : (M, 2) int array, optional
        Contacting particle indices (alpha, beta). None gives no ``virial`` moment.
    pair_force : (M, 3) array
        Force on alpha by beta (N). Required with ``pairs``.
    pair_branch : (M, 3) array, optional
        ``x_alpha - x_beta`` (m), minimum image across the periodic axis. Computed from
        ``position`` (with the minimum image along y when ``period`` is given) if None.
    period : float, optional
        Periodic length along y (m): wraps y for the position moments and gives the
        minimum image of computed branch vectors.
    wall_bead, wall_force, wall_branch : arrays, optional
        Bead-wall contacts: bead index (M,), force on the bead by the wall (M, 3) (N) and
        ``x_bead - contact point`` (M, 3) (m); added to ``virial`` like bead-bead
        contacts (segment from the bead centre to the contact point).

    Returns
    -------
    dict of str to ndarray
        ``name -> array`` of dims ``MOMENT_DIMS[name]`` (shape (nx, nz, ...)); float64,
        except ``count`` and ``snapshots`` (int64). Units in ``MOMENT_ATTRS``. The
        particle moments are (strided) views of one record per bin; stack frames with
        :func:`stack_moments`.

    Examples
    --------
    >>> import numpy as np
    >>> g = Grid(np.linspace(0, 1, 3), np.linspace(0, 1, 3), 1.0)
    >>> m = frame_moments(g, np.array([[0.25, 0.5, 0.25]]), None, None, None)
    >>> int(m["count"][0, 0]), int(m["count"].sum())
    (1, 1)
    """
    tasks, work, out = _prepare(
        grid,
        position,
        velocity,
        radius,
        mass,
        pairs,
        pair_force,
        pair_branch,
        period,
        wall_bead=wall_bead,
        wall_force=wall_force,
        wall_branch=wall_branch,
    )
    _run(tasks, work)
    return out


class PendingMoments:
    """Moments whose kernels are running in the pool threads (:func:`frame_moments_start`).

    ``result()`` waits for them and returns the dict :func:`frame_moments` would have.
    """

    __slots__ = ("_futures", "_out")

    def __init__(self, futures, out):
        self._futures = futures
        self._out = out

    def result(self) -> dict[str, np.ndarray]:
        for fut in self._futures:
            fut.result()
        self._futures = ()
        return self._out


def frame_moments_start(grid: Grid, *args, **kwargs) -> PendingMoments:
    """:func:`frame_moments`, but return as soon as the kernels are started.

    Validation (and any error) happens here, in the caller's thread; on a big frame the
    nogil kernels then run in the pool threads while the caller does something else:
    :func:`granflow.open` reads the next frame from HDF5 meanwhile. h5py holds the GIL
    for a whole dataset read, so the reading must be the *caller's* work and the kernels
    the threads' (the other way round each Python step between kernels waits for a read).
    Results are identical to :func:`frame_moments` (each kernel writes its own arrays).
    """
    tasks, work, out = _prepare(grid, *args, **kwargs)  # kwargs may say checked=True
    if not _concurrent(tasks, work):
        _run(tasks, work)
        return PendingMoments((), out)
    pool = _pool()
    return PendingMoments([pool.submit(fn, *a) for fn, a in tasks], out)


def _prepare(
    grid: Grid,
    position: np.ndarray,
    velocity: np.ndarray | None,
    radius: np.ndarray | None,
    mass: np.ndarray | None,
    pairs: np.ndarray | None = None,
    pair_force: np.ndarray | None = None,
    pair_branch: np.ndarray | None = None,
    period: float | None = None,
    *,
    wall_bead: np.ndarray | None = None,
    wall_force: np.ndarray | None = None,
    wall_branch: np.ndarray | None = None,
    checked: bool = False,
):
    """Validate the inputs; the kernel tasks, their work and the output arrays.

    ``checked=True`` (granflow.open's reader, which has already checked them on reading)
    skips the finiteness passes over position, velocity and the contact forces and
    branches and the range check of the contact indices: ~1.5 ms a frame of full passes
    over 16 MB on the reference size. Shapes, dtypes, masses and radii are still checked.
    """
    if not isinstance(grid, Grid):
        raise TypeError(
            f"frame_moments: grid must be a granflow.fields.Grid; received {type(grid).__name__}."
        )
    pos = _as_array("position", position, (3,), None, finite=not checked)
    n = pos.shape[0]
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    nx, nz = grid.shape
    has_vel = velocity is not None
    has_mass = mass is not None
    vel = (
        np.ascontiguousarray(
            _as_array("velocity", velocity, (3,), n, finite=not checked), dtype=np.float64
        )
        if has_vel
        else np.zeros((0, 3))
    )
    m = (
        _positive("mass", np.ascontiguousarray(_as_array("mass", mass, (), n), dtype=np.float64))
        if has_mass
        else np.zeros(0)
    )
    per = 0.0
    if period is not None:
        per = float(period)
        if not (np.isfinite(per) and per > 0):
            raise ValueError(
                f"frame_moments: period must be a positive length (m) or None; received {period!r}."
            )
        if abs(per - grid.length_y) > 1e-9 * grid.length_y:
            raise ValueError(
                f"frame_moments: period {per!r} m differs from the length the grid's bins span, "
                f"grid.length_y = {grid.length_y!r} m; build the grid with the scene's period "
                "(Grid.for_drum(radius, period, bin_size))."
            )

    acc = np.zeros((nx * nz, _kernels.P_COLUMNS))
    out: dict[str, np.ndarray] = {
        "snapshots": np.ones((nx, nz), dtype=np.int64),
        "count": np.zeros((nx, nz), dtype=np.int64),
    }
    out.update(_record_views(acc.reshape(nx, nz, -1), has_mass, has_vel))
    tasks = [
        (
            _kernels.particle_moments,
            (
                grid.x_edges,
                grid.z_edges,
                grid.y_centre,
                per,
                pos,
                vel,
                m,
                has_vel,
                has_mass,
                out["count"],
                acc,
            ),
        )
    ]
    work = n

    if radius is not None:
        rad = _positive(
            "radius", np.ascontiguousarray(_as_array("radius", radius, (), n), dtype=np.float64)
        )
        vol = np.zeros((nx, nz))
        tasks.append((_kernels.volume_moments, (grid.x_edges, grid.z_edges, pos, rad, vol)))
        work += n
        out["volume"] = vol

    virial_calls = []
    if pairs is not None or wall_bead is not None:
        virial = np.zeros((nx, nz, 3, 3))
        if pairs is not None:
            pr = _as_array("pairs", pairs, (2,), None)
            mc = pr.shape[0]
            if not np.issubdtype(pr.dtype, np.integer):
                raise TypeError(
                    f"frame_moments: pairs must be integer particle indices; received dtype {pr.dtype}."
                )
            if pair_force is None:
                raise ValueError(
                    "frame_moments: pairs were given without pair_force; pass the (M, 3) force on alpha by beta (N)."
                )
            if mc and not checked and (pr.min() < 0 or pr.max() >= n):
                raise ValueError(
                    f"frame_moments: pairs index particles {pr.min()}..{pr.max()} but there are "
                    f"{n} particles; indices must be in [0, {n})."
                )
            f = np.ascontiguousarray(
                _as_array("pair_force", pair_force, (3,), mc, finite=not checked), dtype=np.float64
            )
            if pair_branch is None:
                br = pos[pr[:, 0]] - pos[pr[:, 1]]
                if per > 0:
                    br[:, 1] -= per * np.round(br[:, 1] / per)
            else:
                br = _as_array("pair_branch", pair_branch, (3,), mc, finite=not checked)
            br = np.ascontiguousarray(br, dtype=np.float64)
            first = np.ascontiguousarray(pr[:, 0], dtype=np.int64)
            virial_calls.append((grid.x_edges, grid.z_edges, pos, first, f, br, virial))
            work += mc
        if wall_bead is not None:
            wb = np.asarray(wall_bead)
            if wb.ndim != 1 or not np.issubdtype(wb.dtype, np.integer):
                raise ValueError(
                    f"frame_moments: wall_bead must be a 1-D integer array of bead indices; received shape {wb.shape}, dtype {wb.dtype}."
                )
            mw = wb.size
            if mw and not checked and (wb.min() < 0 or wb.max() >= n):
                raise ValueError(
                    f"frame_moments: wall_bead indexes beads {wb.min()}..{wb.max()} but there are {n}."
                )
            if wall_force is None or wall_branch is None:
                raise ValueError(
                    "frame_moments: wall_bead needs wall_force (N) and wall_branch (m), each (M, 3)."
                )
            wf = np.ascontiguousarray(
                _as_array("wall_force", wall_force, (3,), mw, finite=not checked), dtype=np.float64
            )
            wbr = np.ascontiguousarray(
                _as_array("wall_branch", wall_branch, (3,), mw, finite=not checked),
                dtype=np.float64,
            )
            virial_calls.append(
                (
                    grid.x_edges,
                    grid.z_edges,
                    pos,
                    np.ascontiguousarray(wb, dtype=np.int64),
                    wf,
                    wbr,
                    virial,
                )
            )
            work += mw
        tasks.append((_virial_all, (virial_calls,)))
        out["virial"] = virial
    return tasks, work, out


#: moment -> (first column, size) in the per-bin record of the particle kernel
_RECORD_COLUMNS = {
    "position": (_kernels.P_POSITION, 3),
    "position_position": (_kernels.P_POSITION_POSITION, 9),
    "mass": (_kernels.P_MASS, 1),
    "momentum": (_kernels.P_MOMENTUM, 3),
    "momentum_flux": (_kernels.P_MOMENTUM_FLUX, 9),
    "velocity": (_kernels.P_VELOCITY, 3),
    "velocity_position": (_kernels.P_VELOCITY_POSITION, 9),
    "velocity_velocity": (_kernels.P_VELOCITY_VELOCITY, 9),
}


def _record_views(rec: np.ndarray, has_mass: bool, has_vel: bool) -> dict[str, np.ndarray]:
    """The particle moments as views of records ``rec`` (..., nx, nz, P_COLUMNS)."""
    names = ["position", "position_position"]
    if has_mass:
        names.append("mass")
    if has_vel:
        if has_mass:
            names += ["momentum", "momentum_flux"]
        names += ["velocity", "velocity_position", "velocity_velocity"]
    out = {}
    for name in names:
        start, size = _RECORD_COLUMNS[name]
        if size == 1:
            out[name] = rec[..., start]
        elif size == 3:
            out[name] = rec[..., start : start + 3]
        else:
            out[name] = rec[..., start : start + 9].reshape(rec.shape[:-1] + (3, 3))
    return out


def _common_names(frames: list, caller: str) -> list[str]:
    """The moment names of frame 0, which every frame must carry (errors name ``caller``)."""
    if not frames:
        raise ValueError(f"{caller}: no frames were given (an empty list of moments).")
    names = list(frames[0])
    for t, fr in enumerate(frames):
        if set(fr) != set(names):
            raise ValueError(
                f"{caller}: frame {t} has moments {sorted(fr)} but frame 0 has "
                f"{sorted(names)}; every frame must carry the same moments."
            )
    return names


def stack_moments(frames: Sequence[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Stack per-frame :func:`frame_moments` outputs along a new leading (time) axis.

    The same arrays as ``np.stack`` of each moment, but the particle moments of
    :func:`frame_moments` (views of one record per bin) are stacked as whole records,
    one contiguous copy a frame instead of eight strided gathers.

    Examples
    --------
    >>> g = Grid(np.linspace(0, 1, 3), np.linspace(0, 1, 3), 1.0)
    >>> m = frame_moments(g, np.array([[0.25, 0.5, 0.25]]), None, None, None)
    >>> stack_moments([m, m])["count"].shape
    (2, 2, 2)
    """
    frames = list(frames)
    names = _common_names(frames, "stack_moments")
    out = {}
    record = [k for k in names if k in _RECORD_COLUMNS]
    bases = [_record_base(fr, record) for fr in frames]
    if record and all(b is not None for b in bases):
        nx, nz = np.shape(frames[0]["count"])
        recs = np.stack(bases).reshape(len(frames), nx, nz, -1)
        views = _record_views(recs, "mass" in record, "velocity" in record)
        out.update({k: views[k] for k in record})
    for k in names:
        if k not in out:
            out[k] = np.stack([np.asarray(fr[k]) for fr in frames])
    return {k: out[k] for k in names}


def _record_base(frame: Mapping[str, np.ndarray], record: list[str]):
    """The record array that every particle moment of ``frame`` is a view of, or None."""
    base = getattr(frame[record[0]], "base", None)
    if not isinstance(base, np.ndarray) or base.ndim != 2:
        return None
    if base.shape[1] != _kernels.P_COLUMNS or not base.flags.c_contiguous:
        return None
    n_bins = int(np.size(frame["count"])) if "count" in frame else -1
    if base.shape[0] != n_bins:
        return None
    views = _record_views(base.reshape(np.shape(frame["count"]) + (-1,)), True, True)
    for k in record:
        arr = frame[k]
        if getattr(arr, "base", None) is not base or not (
            arr.shape == views[k].shape
            and arr.strides == views[k].strides
            and arr.__array_interface__["data"][0] == views[k].__array_interface__["data"][0]
        ):
            return None
    return base


def _virial_all(calls):
    # bead-bead then bead-wall contacts into the same array: one task, in order
    for args in calls:
        _kernels.virial_moments(*args)


#: below this many particles + contacts the kernels run one after the other
CONCURRENT_WORK = 50_000
_POOL = None
_POOL_PID = None


def _concurrent(tasks, work: int) -> bool:
    return work >= CONCURRENT_WORK and len(tasks) > 1 and (os.cpu_count() or 1) >= 2


def _pool() -> ThreadPoolExecutor:
    global _POOL, _POOL_PID
    if _POOL is None or _POOL_PID != os.getpid():  # a forked worker has no pool threads
        _POOL_PID = os.getpid()
        # three workers, one per kernel, even on two cores: the caller is busy reading
        _POOL = ThreadPoolExecutor(max_workers=3, thread_name_prefix="granflow-fields")
    return _POOL


def _run(tasks, work: int) -> None:
    """Run the (nogil) kernels; on a big frame, concurrently in threads: each task
    writes only its own output arrays, so the result does not depend on the schedule."""
    if not _concurrent(tasks, work):
        for fn, args in tasks:
            fn(*args)
        return
    futures = [_pool().submit(fn, *args) for fn, args in tasks]
    for fut in futures:
        fut.result()


def _stack(
    moments: Sequence[Mapping[str, np.ndarray]] | Mapping[str, np.ndarray],
) -> dict[str, np.ndarray]:
    if isinstance(moments, Mapping):
        return {k: np.asarray(v) for k, v in moments.items()}
    frames = list(moments)
    _common_names(frames, "moments_to_dataset")
    return stack_moments(frames)


def moments_to_dataset(
    moments: Sequence[Mapping[str, np.ndarray]] | Mapping[str, np.ndarray],
    grid: Grid,
    time: Any,
    step: Any,
    attrs: Mapping[str, Any] | None = None,
) -> xr.Dataset:
    """Stack per-frame moments into a Dataset of ``moment_<name>`` variables.

    Parameters
    ----------
    moments : list of dict, or dict of arrays
        Per-frame outputs of :func:`frame_moments`, or a dict whose arrays carry a
        leading time axis (shape (T, nx, nz, ...)).
    grid : Grid
        The grid they were binned on (stored in the attrs, see :meth:`Grid.from_dataset`).
    time : (T,) array
        Snapshot times (s).
    step : (T,) array
        Snapshot integration steps.
    attrs : dict, optional
        Extra Dataset attributes (scene parameters, ``notes``...).

    Returns
    -------
    xarray.Dataset
        Variables ``moment_<name>`` on ``("time",) + MOMENT_DIMS[name]``; coords ``x``,
        ``z`` (bin centres, m), ``i``, ``j`` (``["x", "y", "z"]``), ``time`` (s),
        ``step``, ``inside`` and ``bin_volume`` (m3) on (x, z).
    """
    if not isinstance(grid, Grid):
        raise TypeError(
            f"moments_to_dataset: grid must be a granflow.fields.Grid; received {type(grid).__name__}."
        )
    arrays = _stack(moments)
    time = np.atleast_1d(np.asarray(time, dtype=np.float64))
    step = np.atleast_1d(np.asarray(step)).astype(np.int64)
    nt = time.size
    if step.shape != time.shape:
        raise ValueError(
            f"moments_to_dataset: step has shape {step.shape} but time has {time.shape}; one of each per frame."
        )
    data_vars = {}
    for name, arr in arrays.items():
        if name not in MOMENT_DIMS:
            raise ValueError(
                f"moments_to_dataset: unknown moment {name!r}; known: {sorted(MOMENT_DIMS)}."
            )
        dims = ("time",) + MOMENT_DIMS[name]
        want = (nt, *grid.shape, *(3,) * (len(dims) - 3))
        if arr.shape != want:
            raise ValueError(
                f"moments_to_dataset: moment {name!r} has shape {arr.shape}; expected {want} "
                f"(time, x, z, ...) for {nt} frames on a {grid.shape[0]} x {grid.shape[1]} grid."
            )
        units, long_name = MOMENT_ATTRS[name]
        data_vars[f"moment_{name}"] = (dims, arr, {"units": units, "long_name": long_name})
    coords = {
        "time": ("time", time, {"units": "s", "long_name": "time"}),
        "step": ("time", step, {"units": "1", "long_name": "integration step"}),
        "x": ("x", grid.x, {"units": "m", "long_name": "bin centre x"}),
        "z": ("z", grid.z, {"units": "m", "long_name": "bin centre z"}),
        "i": ("i", ["x", "y", "z"], {"long_name": "tensor row component"}),
        "j": ("j", ["x", "y", "z"], {"long_name": "tensor column component"}),
        "inside": (
            ("x", "z"),
            grid.inside,
            {"units": "1", "long_name": "bin entirely inside the drum"},
        ),
        "bin_volume": (("x", "z"), grid.bin_volume, {"units": "m3", "long_name": "bin volume"}),
    }
    ds_attrs = dict(attrs or {})
    ds_attrs.update(grid.attrs())
    return xr.Dataset(data_vars, coords=coords, attrs=ds_attrs)
