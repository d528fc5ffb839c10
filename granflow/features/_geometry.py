"""Plane geometry for the flow features: the binned field, interpolation, polylines.

Internal helpers shared by the surfaces, slices and fluxes. Everything here works on plain
NumPy arrays in the (x, z) plane of rotation, in metres; xarray lives in the public
functions that call these.

The binned field
----------------
:func:`steady_field` collapses a Dataset of the contract (:doc:`/dataset`) to one (x, z) map: the
velocity is averaged over ``time`` with the density as weight (the mass-weighted mean,
exact for bins of equal volume), ``bead_count`` and ``packing_fraction`` are time means. A bin is
*occupied* when its mean count per time entry is at least ``min_count`` (and, with
``inside_only``, when it lies entirely inside the drum); unoccupied bins are NaN for the
velocity, whatever the Dataset holds there. The default ``min_count`` is 5 % of a full
bin's count (the 95th percentile of the mean counts of the bins inside the drum): an
absolute number of beads would mean a different occupancy at every bin size, and a bin
visited only by airborne beads (a few % of the time) is not bed. On a 35 rpm run with bins
of 0.75-2 d this threshold balanced the rising and falling fluxes within 9 %, where one
bead per frame lost the dilute top of the flowing layer at small bins (up to 43 % short)
and 1 % of a full bin let airborne bins distort the surfaces.

Interpolation
-------------
:func:`bilinear` interpolates bin-centre values linearly in x and z (the "linear
interpolation of the binned field" of the reference's Algorithm 2). A point in a cell with
missing (NaN) corners takes the weighted mean of the finite corners when their bilinear
weights sum to at least one half, so that a bin's value covers its own area up to its
edges; otherwise the point is NaN. A convex combination never overshoots its corners.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr

from granflow.errors import FeatureError

#: default occupancy threshold, as a fraction of the mean count of a full bin
MIN_FILL = 0.05

__all__ = [
    "MIN_FILL",
    "Field",
    "steady_field",
    "bilinear",
    "Polyline",
    "moving_average",
    "ray_polyline",
    "circle_exit",
]


@dataclass
class Field:
    """One (x, z) map of a drum run, plain arrays (see the module docstring)."""

    x: np.ndarray  # (nx,) bin centres [m]
    z: np.ndarray  # (nz,) bin centres [m]
    velocity: np.ndarray  # (nx, nz, 3) [m s-1], NaN where unoccupied
    count: np.ndarray  # (nx, nz) mean particle centres per time entry
    packing: np.ndarray | None  # (nx, nz) mean packing fraction, 0 where empty
    inside: np.ndarray  # (nx, nz) bool
    occupied: np.ndarray  # (nx, nz) bool
    drum_radius: float  # [m]
    centre: np.ndarray  # (2,) drum axis (x, z) [m]
    bead_diameter: float  # [m]
    gravity: float  # |g| [m s-2]

    @property
    def dx(self) -> float:
        return float(np.median(np.diff(self.x))) if self.x.size > 1 else np.nan

    @property
    def dz(self) -> float:
        return float(np.median(np.diff(self.z))) if self.z.size > 1 else np.nan

    @property
    def bin_size(self) -> float:
        """The larger bin side [m]."""
        return max(self.dx, self.dz)

    @property
    def speed(self) -> np.ndarray:
        return np.sqrt(np.sum(self.velocity**2, axis=-1))


def _attr(ds: xr.Dataset, name: str, given, who: str) -> float:
    if given is not None:
        return float(given)
    if name not in ds.attrs:
        raise FeatureError(
            f"{who}: the Dataset has no attribute {name!r}; expected the scene parameters "
            f"that granflow.open attaches (drum_radius, bead_diameter, gravity, ...); "
            f"pass {name}=... explicitly"
        )
    return float(ds.attrs[name])


def steady_field(
    ds: xr.Dataset,
    *,
    who: str = "steady_field",
    min_count: float | None = None,
    inside_only: bool = True,
    need_velocity: bool = True,
    drum_radius: float | None = None,
    bead_diameter: float | None = None,
    centre: tuple[float, float] = (0.0, 0.0),
) -> Field:
    """Collapse ``ds`` (dims [time,] x, z[, i]) to one :class:`Field`.

    The map every flow feature is measured on: the density-weighted time mean of the
    velocity (NaN in unoccupied bins), the time means of the count and the packing
    fraction, and the occupied bins.

    Parameters
    ----------
    ds : xarray.Dataset
        Fields of one run (granflow contract: dims x, z, optionally time; ``bead_count``,
        ``velocity`` unless ``need_velocity`` is False).
    who : str
        The caller's name, which starts every error message.
    min_count : float, optional
        Bins with a smaller mean count per time entry are unoccupied (default 5 % of a
        full bin's mean count).
    inside_only : bool
        Only bins entirely inside the drum are occupied.
    need_velocity : bool
        Refuse a Dataset without ``velocity``.
    drum_radius, bead_diameter : float, optional
        m; default the Dataset's attrs of the same names.
    centre : (float, float)
        The drum axis (x, z), m.

    Returns
    -------
    Field
        Plain NumPy arrays in m and m s-1.

    Raises
    ------
    FeatureError
        Naming ``who``, for a Dataset that is not of the contract.
    """
    if not isinstance(ds, xr.Dataset):
        raise FeatureError(
            f"{who}: expected an xarray.Dataset of the granflow contract (granflow.open), "
            f"received {type(ds).__name__}"
        )
    for dim in ("x", "z"):
        if dim not in ds.dims:
            raise FeatureError(
                f"{who}: the Dataset has no {dim!r} dimension (dims {tuple(ds.dims)}); "
                "expected bin centres on dims x and z as granflow.open returns"
            )
    need = ["bead_count"] + (["velocity"] if need_velocity else [])
    missing = [v for v in need if v not in ds]
    if missing:
        raise FeatureError(
            f"{who}: the Dataset lacks the variable(s) {missing}; expected 'bead_count' and "
            "'velocity' (time, x, z, i) of the granflow contract"
        )
    allowed = {"time", "x", "z", "i", "j"}
    extra = [d for d in ds["bead_count"].dims if d not in allowed]
    if need_velocity:
        extra += [d for d in ds["velocity"].dims if d not in allowed and d not in extra]
    if extra:
        raise FeatureError(
            f"{who}: the Dataset has extra dimension(s) {extra}: features are computed for "
            f"one run; select one (e.g. ds.sel({extra[0]}=...)) or use "
            "granflow.features.scaling_table, which loops over runs"
        )
    R = _attr(ds, "drum_radius", drum_radius, who)
    d = _attr(ds, "bead_diameter", bead_diameter, who)
    grav = ds.attrs.get("gravity", None)
    g = float(np.linalg.norm(np.asarray(grav, dtype=float))) if grav is not None else 9.81
    _refuse_fast_drum(ds, R, g, grav is not None, who)
    x = np.asarray(ds["x"].values, dtype=float)
    z = np.asarray(ds["z"].values, dtype=float)

    count = ds["bead_count"].transpose(..., "x", "z")
    has_time = "time" in count.dims
    cnt = np.asarray(count.values, dtype=float)
    cnt = np.where(np.isfinite(cnt), cnt, 0.0)
    cnt_mean = cnt.mean(axis=0) if has_time else cnt

    if "inside" in ds.coords or "inside" in ds:
        inside = np.asarray(ds["inside"].transpose("x", "z").values, dtype=bool)
    else:
        X, Z = np.meshgrid(x, z, indexing="ij")
        hx, hz = 0.5 * np.median(np.diff(x)), 0.5 * np.median(np.diff(z))
        far = np.max(
            [
                np.hypot(X - centre[0] + sx * hx, Z - centre[1] + sz * hz)
                for sx in (-1, 1)
                for sz in (-1, 1)
            ],
            axis=0,
        )
        inside = far <= R
    if min_count is None:
        # 5 % of a full bin: the 95th percentile of the mean counts of the inside bins
        filled = cnt_mean[inside & (cnt_mean > 0)]
        full = float(np.quantile(filled, 0.95)) if filled.size else 0.0
        min_count = max(MIN_FILL * full, 1e-12)
    occupied = cnt_mean >= min_count
    if inside_only:
        occupied &= inside

    vel = np.full(cnt_mean.shape + (3,), np.nan)
    if need_velocity:
        v = ds["velocity"].transpose(..., "x", "z", "i")
        vals = np.asarray(v.values, dtype=float)
        if "density" in ds:
            w = np.asarray(ds["density"].transpose(..., "x", "z").values, dtype=float)
        else:
            w = cnt
        w = np.where(np.isfinite(w) & (w > 0), w, 0.0)
        ok = np.all(np.isfinite(vals), axis=-1) & (w > 0)
        if has_time:
            ww = np.where(ok, w, 0.0)
            num = np.einsum("t...,t...k->...k", ww, np.where(ok[..., None], vals, 0.0))
            den = ww.sum(axis=0)
            with np.errstate(invalid="ignore", divide="ignore"):
                vel = num / den[..., None]
            vel[den <= 0] = np.nan
        else:
            vel = np.where(ok[..., None], vals, np.nan)
        vel[~occupied] = np.nan

    packing = None
    if "packing_fraction" in ds:
        phi = np.asarray(ds["packing_fraction"].transpose(..., "x", "z").values, dtype=float)
        phi = np.where(np.isfinite(phi), phi, 0.0)
        packing = phi.mean(axis=0) if "time" in ds["packing_fraction"].dims else phi

    return Field(
        x=x,
        z=z,
        velocity=vel,
        count=cnt_mean,
        packing=packing,
        inside=inside,
        occupied=occupied,
        drum_radius=R,
        centre=np.asarray(centre, dtype=float),
        bead_diameter=d,
        gravity=g,
    )


#: above this Froude number the bed has no flowing layer (docs/stability.rst)
MAX_FROUDE = 1.0


def _refuse_fast_drum(ds: xr.Dataset, R: float, g: float, known_g: bool, who: str) -> None:
    """A drum above Froude number 1 (``omega^2 R / g``) has no flowing layer to measure.

    Above 1 the wall can hold beads against gravity all the way round: the regime maps put
    cataracting and centrifuging there, not the rolling layer the features fit. Measured
    on the small drum (docs/stability.rst): the bed slips on the wall at Froude 1-1.5, is
    thrown across the drum at 3 and turns as a solid ring from 6.
    """
    rpm = ds.attrs.get("drum_rpm")
    if rpm is None or not known_g or not g > 0:
        return
    try:
        rpm = float(rpm)
    except (TypeError, ValueError):
        return
    fr = (rpm * 2.0 * np.pi / 60.0) ** 2 * R / g
    if fr > MAX_FROUDE:
        below = np.sqrt(MAX_FROUDE * g / R) * 60.0 / (2.0 * np.pi)
        raise FeatureError(
            f"{who}: the drum's Froude number omega^2 R / g = {fr:.3g} is above 1 ({rpm:g} "
            f"rpm, R = {R:g} m): the bed slips, cataracts or centrifuges into a ring; it "
            "has no flowing layer or free surface to measure (docs/stability.rst); the "
            f"flow features need a run below {below:.4g} rpm"
        )


def bilinear(
    x: np.ndarray, z: np.ndarray, values: np.ndarray, px, pz, min_weight: float = 0.5
) -> np.ndarray:
    """Interpolate ``values`` (nx, nz[, k]) at points (px, pz) (see the module docstring).

    Points outside the rectangle of bin centres are NaN.
    """
    px = np.asarray(px, dtype=float)
    pz = np.asarray(pz, dtype=float)
    shape = np.broadcast(px, pz).shape
    px, pz = np.broadcast_to(px, shape).ravel(), np.broadcast_to(pz, shape).ravel()
    vals = values if values.ndim == 3 else values[..., None]
    k = vals.shape[-1]
    out = np.full((px.size, k), np.nan)
    if x.size < 2 or z.size < 2:
        return out.reshape(shape + ((k,) if values.ndim == 3 else ()))
    ok = (
        np.isfinite(px)
        & np.isfinite(pz)
        & (px >= x[0])
        & (px <= x[-1])
        & (pz >= z[0])
        & (pz <= z[-1])
    )
    i = np.clip(np.searchsorted(x, px[ok]) - 1, 0, x.size - 2)
    j = np.clip(np.searchsorted(z, pz[ok]) - 1, 0, z.size - 2)
    t = (px[ok] - x[i]) / (x[i + 1] - x[i])
    s = (pz[ok] - z[j]) / (z[j + 1] - z[j])
    acc = np.zeros((i.size, k))
    wsum = np.zeros(i.size)
    for di, dj, w in (
        (0, 0, (1 - t) * (1 - s)),
        (1, 0, t * (1 - s)),
        (0, 1, (1 - t) * s),
        (1, 1, t * s),
    ):
        c = vals[i + di, j + dj]  # (m, k)
        fin = np.all(np.isfinite(c), axis=-1)
        wf = np.where(fin, w, 0.0)
        acc += wf[:, None] * np.where(fin[:, None], c, 0.0)
        wsum += wf
    with np.errstate(invalid="ignore", divide="ignore"):
        res = acc / wsum[:, None]
    res[wsum < min_weight - 1e-12] = np.nan
    out[ok] = res
    return out.reshape(shape + ((k,) if values.ndim == 3 else ()))


def moving_average(points: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average of (n, 2) points, window shrinking symmetrically at the ends.

    Points on a straight line stay on it (an average of collinear points is on the line);
    the two end points are kept.
    """
    window = int(window)
    if window < 1 or window % 2 == 0:
        raise FeatureError(f"smooth must be an odd positive number of points, received {window}")
    n = len(points)
    if window == 1 or n < 3:
        return points.copy()
    half = window // 2
    out = np.empty_like(points)
    csum = np.vstack([np.zeros((1, points.shape[1])), np.cumsum(points, axis=0)])
    for k in range(n):
        h = min(half, k, n - 1 - k)
        out[k] = (csum[k + h + 1] - csum[k - h]) / (2 * h + 1)
    return out


class Polyline:
    """An ordered polyline of (n, 2) points with arc-length parametrisation."""

    def __init__(self, points: np.ndarray):
        pts = np.asarray(points, dtype=float)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        keep = np.ones(len(pts), dtype=bool)
        if len(pts) > 1:
            keep[1:] = np.any(np.diff(pts, axis=0) != 0.0, axis=1)
        self.points = pts[keep]
        seg = np.diff(self.points, axis=0)
        self.arc = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])

    @property
    def length(self) -> float:
        return float(self.arc[-1]) if self.arc.size else 0.0

    def at(self, sigma) -> np.ndarray:
        """Points at arc lengths ``sigma`` (m), clipped to the ends."""
        sigma = np.clip(np.asarray(sigma, dtype=float), 0.0, self.length)
        return np.stack(
            [
                np.interp(sigma, self.arc, self.points[:, 0]),
                np.interp(sigma, self.arc, self.points[:, 1]),
            ],
            axis=-1,
        )

    def tangent(self, sigma, half_width: float) -> np.ndarray:
        """Unit tangents (along increasing arc) by a central difference over ±half_width."""
        sigma = np.asarray(sigma, dtype=float)
        a = self.at(sigma - half_width)
        b = self.at(sigma + half_width)
        t = b - a
        norm = np.hypot(t[..., 0], t[..., 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            return t / norm[..., None]


def ray_polyline(origin: np.ndarray, direction: np.ndarray, line: Polyline):
    """First crossing of rays ``origin + r direction`` (r >= 0) with a polyline.

    Parameters are (m, 2) arrays. Returns (r, sigma): the distance along each ray (NaN where
    the ray misses) and the arc length of the crossing on ``line``.
    """
    P = line.points
    m = origin.shape[0]
    r_out = np.full(m, np.nan)
    s_out = np.full(m, np.nan)
    if P.shape[0] < 2:
        return r_out, s_out
    A, B = P[:-1], P[1:]
    E = B - A  # (ns, 2)
    for q in range(m):
        o, dvec = origin[q], direction[q]
        den = dvec[0] * E[:, 1] - dvec[1] * E[:, 0]
        w = A - o
        with np.errstate(invalid="ignore", divide="ignore"):
            r = (w[:, 0] * E[:, 1] - w[:, 1] * E[:, 0]) / den
            u = (w[:, 0] * dvec[1] - w[:, 1] * dvec[0]) / den
        ok = (np.abs(den) > 1e-300) & (r >= -1e-12) & (u >= -1e-12) & (u <= 1 + 1e-12)
        if np.any(ok):
            k = np.flatnonzero(ok)[np.argmin(r[ok])]
            r_out[q] = max(r[k], 0.0)
            seglen = np.hypot(E[k, 0], E[k, 1])
            s_out[q] = line.arc[k] + np.clip(u[k], 0.0, 1.0) * seglen
    return r_out, s_out


def circle_exit(
    origin: np.ndarray, direction: np.ndarray, centre: np.ndarray, radius: float
) -> np.ndarray:
    """Largest r with |origin + r direction - centre| = radius (NaN if the line misses)."""
    w = origin - centre
    b = np.sum(w * direction, axis=-1)
    c = np.sum(w * w, axis=-1) - radius**2
    disc = b * b - c
    with np.errstate(invalid="ignore"):
        return np.where(disc >= 0, -b + np.sqrt(np.maximum(disc, 0.0)), np.nan)
