"""Settling of a drum run: head, departure shoulder, centre of mass, steady state (§3.4.3).

The reference tracks three heights to decide when a run has settled (eqs 3.26-3.28):

* the head ``H_h = max_i z_i`` over all beads;
* the departure shoulder ``H_d = max z`` over the beads touching the drum wall;
* the centre of mass ``H_c = (1/N) Σ x_i`` (all beads of equal mass in the reference; here
  the mass-weighted mean, which is the same for equal masses).

:func:`settling` reads them from ``/observables`` of a granflow H5MD file (docs/h5md.rst)
when the file has them, and otherwise computes them from the frames: positions, radii and
the drum radius (``/parameters``), a bead touching the drum when its distance from the axis
(x = z = 0) plus its radius is at least the drum radius minus ``contact_tolerance``, or
from the recorded bead-wall contacts (wall -1) when the file has them.

:func:`steady_state` proposes the first frame to analyse. Criterion (a moving-window drift
test): each series is cut into consecutive windows of ``window`` frames; the reference
level ``M`` and spread ``s`` are the mean and standard deviation of the window means over
the last ``tail`` fraction of the run, which is assumed steady (and checked: a linear trend
of those window means whose t-statistic exceeds ``z`` means the run still drifts, an
error). The run is steady from the first window after which every window mean lies within
``z s`` of ``M``. Using the spread of window means, not of single frames, accounts for the
correlation of successive frames. The proposed frame is the latest over the series.
"""

from __future__ import annotations

import os

import numpy as np
import xarray as xr

from granflow.errors import FeatureError

__all__ = ["settling", "settling_from_positions", "steady_state"]

_NAMES = ("head", "shoulder", "centre_of_mass")


def _series_dataset(time, step, head, shoulder, com, source, attrs) -> xr.Dataset:
    ds = xr.Dataset(
        {
            "head": ("time", head, {"units": "m", "long_name": "head H_h (max z of the beads)"}),
            "shoulder": (
                "time",
                shoulder,
                {"units": "m", "long_name": "departure shoulder H_d (max z of beads on the drum)"},
            ),
            "centre_of_mass": (
                ("time", "i"),
                com,
                {"units": "m", "long_name": "centre of mass H_c"},
            ),
        },
        coords={
            "time": ("time", np.asarray(time, float), {"units": "s", "long_name": "time"}),
            "step": ("time", np.asarray(step, np.int64), {"units": "1", "long_name": "step"}),
            "i": ["x", "y", "z"],
        },
    )
    ds.attrs.update(feature="settling", source=source, **attrs)
    return ds


def settling_from_positions(
    position,
    radius,
    drum_radius: float,
    *,
    mass=None,
    time=None,
    step=None,
    contact_tolerance: float = 0.0,
    centre: tuple[float, float] = (0.0, 0.0),
) -> xr.Dataset:
    """Head, shoulder and centre of mass of frames given as arrays.

    Parameters
    ----------
    position : array (T, N, 3)
        Bead centres (m).
    radius : array (N,)
        Bead radii (m).
    drum_radius : float
        m; the drum axis is along y through ``centre`` (x, z).
    mass : array (N,), optional
        kg; default equal masses.
    time, step : array (T,), optional
        Frame times (s) and steps; default 0, 1, ...
    contact_tolerance : float
        m; a bead touches the drum when ``|r_xz - centre| + radius >= drum_radius - tol``.

    Returns
    -------
    xarray.Dataset
        ``head``, ``shoulder`` (m) on ``time``; ``centre_of_mass`` (m) on (time, i).
        ``shoulder`` is NaN in a frame where no bead touches the drum.
    """
    pos = np.asarray(position, dtype=float)
    if pos.ndim == 2:
        pos = pos[None]
    if pos.ndim != 3 or pos.shape[-1] != 3:
        raise FeatureError(f"settling: position must be (T, N, 3), received shape {pos.shape}")
    T, N, _ = pos.shape
    rad = np.broadcast_to(np.asarray(radius, dtype=float), (N,))
    m = np.ones(N) if mass is None else np.broadcast_to(np.asarray(mass, dtype=float), (N,))
    if N == 0:
        raise FeatureError("settling: the frames hold no beads")
    dist = np.hypot(pos[..., 0] - centre[0], pos[..., 2] - centre[1])
    touching = dist + rad[None] >= drum_radius - contact_tolerance
    z = pos[..., 2]
    head = z.max(axis=1)
    shoulder = np.where(touching.any(axis=1), np.where(touching, z, -np.inf).max(axis=1), np.nan)
    com = np.einsum("n,tnk->tk", m, pos) / m.sum()
    time = np.arange(T, dtype=float) if time is None else np.asarray(time, float)
    step = np.arange(T) if step is None else np.asarray(step)
    return _series_dataset(
        time, step, head, shoulder, com, "frames", {"drum_radius": float(drum_radius)}
    )


def settling(
    path: str | os.PathLike, *, source: str = "auto", contact_tolerance: float = 0.0
) -> xr.Dataset:
    """Head, departure shoulder and centre-of-mass series of a granflow H5MD run.

    Parameters
    ----------
    path : str or path-like
        A granflow H5MD file (docs/h5md.rst).
    source : {"auto", "observables", "frames"}
        ``"observables"``: read ``/observables/{head, shoulder, centre_of_mass}``;
        ``"frames"``: compute from ``/particles/beads`` (positions, radii) and
        ``/parameters`` drum_radius, using ``/contacts/bead_wall`` when present;
        ``"auto"``: observables when the file has all three, frames otherwise.
    contact_tolerance : float
        m; see :func:`settling_from_positions` (frames without wall contacts only).

    Returns
    -------
    xarray.Dataset
        ``head``, ``shoulder`` (m) on ``time`` (s, with coord ``step``),
        ``centre_of_mass`` on (time, i); attrs ``source``, ``drum_radius``.

    Raises
    ------
    FileNotFoundError, FeatureError
        Missing file; missing groups (named) for the source asked.
    """
    from granflow.errors import MissingDataError, TrajectoryError
    from granflow.h5md import H5MDSource, read_observables, read_parameters

    path = os.fspath(path)
    if source not in ("auto", "observables", "frames"):
        raise FeatureError(
            f"settling: source must be 'auto', 'observables' or 'frames', received {source!r}"
        )
    if not os.path.exists(path):
        raise FileNotFoundError(f"settling: {path}: no such file")
    params = read_parameters(path)
    R = float(params["drum_radius"]) if "drum_radius" in params else None
    try:
        obs = read_observables(path)
    except MissingDataError:
        obs = None
    have_obs = obs is not None and all(k in obs.values for k in _NAMES)
    if source == "observables" and not have_obs:
        raise FeatureError(
            f"settling: {path}: /observables lacks one of {list(_NAMES)} "
            "(docs/h5md.rst); use source='frames'"
        )
    if source in ("auto", "observables") and have_obs:
        n = len(obs.values["head"])
        time = obs.time if obs.time is not None else np.arange(n, dtype=float)
        step = obs.step if obs.step is not None else np.arange(n)
        com = np.asarray(obs.values["centre_of_mass"], float).reshape(n, -1)
        attrs = {"drum_radius": R} if R is not None else {}
        return _series_dataset(
            time,
            step,
            np.asarray(obs.values["head"], float),
            np.asarray(obs.values["shoulder"], float),
            com,
            "observables",
            attrs,
        )
    try:
        src = H5MDSource(path)
    except MissingDataError:
        raise FeatureError(
            f"settling: {path}: no /particles/beads/position; not a granflow "
            "H5MD file (docs/h5md.rst)"
        ) from None
    except TrajectoryError as exc:
        raise FeatureError(f"settling: {exc}") from None
    with src:
        if R is None:
            raise FeatureError(
                f"settling: {path}: /parameters has no drum_radius; the departure "
                "shoulder needs a drum"
            )
        if src.radius is None:
            raise FeatureError(
                f"settling: {path}: /particles/beads/radius is missing; the "
                "shoulder needs the radii"
            )
        n = src.n_frames
        rad, mass = src.radius, src.mass
        time, step = src.time, src.step
        head, shoulder, com = np.empty(n), np.empty(n), np.empty((n, 3))
        for t in range(n):
            pos = src.read("position", t)
            one = settling_from_positions(
                pos[None], rad, R, mass=mass, contact_tolerance=contact_tolerance
            )
            head[t] = float(one["head"][0])
            com[t] = one["centre_of_mass"].values[0]
            if src.has_wall_contacts:
                c = src.read_contacts(t)
                beads = c.wall_bead[c.wall == -1]
                shoulder[t] = float(pos[beads, 2].max()) if beads.size else np.nan
            else:
                shoulder[t] = float(one["shoulder"][0])
    return _series_dataset(time, step, head, shoulder, com, "frames", {"drum_radius": R})


def _first_steady(y: np.ndarray, window: int, z: float, tail: float, name: str) -> int:
    y = np.asarray(y, dtype=float)
    nw = y.size // window
    if nw < 2 / tail + 1 or nw < 4:
        raise FeatureError(
            f"steady_state: the series {name!r} has {y.size} frames = {nw} windows of "
            f"{window}; need at least {max(4, int(np.ceil(2 / tail + 1)))} windows (a longer "
            "run or a smaller window)"
        )
    means = y[: nw * window].reshape(nw, window).mean(axis=1)
    nt = max(3, int(round(tail * nw)))
    ref = means[-nt:]
    M, s = ref.mean(), ref.std(ddof=1)
    # drift check of the tail: t-statistic of the slope of its window means
    k = np.arange(nt, dtype=float)
    kc = k - k.mean()
    slope = np.sum(kc * (ref - M)) / np.sum(kc**2)
    res = ref - M - slope * kc
    dof = nt - 2
    se = np.sqrt(np.sum(res**2) / dof / np.sum(kc**2)) if dof > 0 else np.inf
    scale = max(abs(M), np.max(np.abs(y)), 1e-300)
    if se > 0 and abs(slope) / se > z and abs(slope) * nt > 1e-12 * scale:
        raise FeatureError(
            f"steady_state: the series {name!r} still drifts over the last {tail:.0%} of the "
            f"run (trend t = {abs(slope) / se:.1f} > z = {z}); run longer, or lower tail"
        )
    tol = z * s if s > 0 else 1e-12 * scale
    bad = np.flatnonzero(np.abs(means - M) > tol)
    first_window = int(bad[-1]) + 1 if bad.size else 0
    return first_window * window


def steady_state(
    series: xr.Dataset,
    *,
    window: int = 10,
    z: float = 3.0,
    tail: float = 0.5,
    names=("head", "shoulder", "centre_of_mass"),
) -> xr.Dataset:
    """Propose the first frame of the steady state (see the module docstring).

    Parameters
    ----------
    series : xarray.Dataset
        From :func:`settling` (any Dataset of series on ``time``).
    window : int
        Frames per window.
    z : float
        Tolerance in standard deviations of the tail's window means (and the drift test's
        t threshold).
    tail : float
        Fraction of the run (at its end) taken as the steady reference.
    names : sequence of str
        The series tested.

    Returns
    -------
    xarray.Dataset
        ``first_frame`` (int) and ``first_time`` (s), the latest over the series, and
        ``series_first_frame`` on dim ``series``; attrs the criterion.

    A vector series (``centre_of_mass``) is tested by its x and z components (the x shift
    of the centre of mass is how the bed's tilt settles; y is the periodic axis). NaN values
    at the start of a series (a shoulder before any bead touches the drum) count as
    transient; a series with NaN values later on is skipped and listed in
    ``attrs["skipped"]``.

    Raises
    ------
    FeatureError
        Too few frames, every series NaN, or a series still drifting at the end of the run.
    """
    if int(window) < 1:
        raise FeatureError(f"steady_state: window must be >= 1 frame, received {window}")
    if not 0 < tail <= 1:
        raise FeatureError(f"steady_state: tail must lie in (0, 1], received {tail}")
    names = [nm for nm in names if nm in series]
    if not names:
        raise FeatureError(
            "steady_state: none of the series head, shoulder, centre_of_mass "
            "is in the Dataset; pass names=[...]"
        )
    items = []
    for nm in names:
        y = series[nm]
        if "i" in y.dims:  # a vector series: its x and z components (y is the drum axis)
            items += [
                (f"{nm}_{c}", np.asarray(y.sel(i=c).values, float))
                for c in ("x", "z")
                if c in y["i"].values
            ]
        else:
            items.append((nm, np.asarray(y.values, float)))
    firsts, used, skipped = [], [], []
    for nm, yv in items:
        fin = np.isfinite(yv)
        lead = int(np.argmax(fin)) if fin.any() else yv.size
        if not fin[lead:].all() or lead == yv.size:
            skipped.append(nm)  # NaN inside the run: not a usable series
            continue
        # NaN only at the start (a shoulder before any bead touches the drum): transient
        firsts.append(lead + _first_steady(yv[lead:], int(window), float(z), float(tail), nm))
        used.append(nm)
    if not used:
        raise FeatureError(f"steady_state: every series tested ({names}) has NaN values")
    names = used
    first = int(max(firsts))
    tcoord = series["time"].values if "time" in series.coords else np.arange(series.sizes["time"])
    out = xr.Dataset(
        {
            "first_frame": ((), first, {"units": "1", "long_name": "first steady frame"}),
            "first_time": (
                (),
                float(tcoord[first]) if first < len(tcoord) else np.nan,
                {"units": "s", "long_name": "time of the first steady frame"},
            ),
            "series_first_frame": (
                "series",
                np.asarray(firsts, int),
                {"units": "1", "long_name": "first steady frame per series"},
            ),
        },
        coords={"series": names},
    )
    out.attrs.update(
        feature="steady_state",
        window=int(window),
        z=float(z),
        tail=float(tail),
        criterion="every later window mean within z sd (of the tail's window "
        "means) of the tail level; no significant drift in the tail",
        skipped=", ".join(skipped),
    )
    return out
