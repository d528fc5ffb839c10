"""Free and equilibrium surfaces, head and toe, centre of circulation (thesis §2.2, §5.7).

In a rolling drum the bed splits into a thin *flowing layer* running down the slope and a
*rising layer* turning with the drum. The **free surface** bounds the bed from above; the
**equilibrium surface** separates the down-flowing from the rising material; the **head**
and **toe** are the highest and lowest points of the free surface; the **centre of
circulation** is the one stationary point of the bed.

Every function takes a Dataset of the granflow contract (``granflow.open``; dims [time,]
x, z, i) for one run. A time dimension is collapsed first: velocity averaged with the
density as weight, count and packing fraction as time means (``_geometry.steady_field``).
Surfaces are returned as :class:`xarray.Dataset` of points on dim ``point``, ordered from
the head end to the toe end, with variables ``x`` and ``z`` in metres.

Algorithms
----------
Free surface, ``method="occupied"`` (the reference's): the centres of the occupied bins
(mean count per time entry >= ``min_count``, by default 5 % of a full bin's, inside the
drum, largest 8-connected group, so
that airborne beads are left out) are triangulated (:class:`scipy.spatial.Delaunay`);
triangles with an edge longer than 1.5 bin sides are dropped (they bridge gaps, as the
convex hull would); the boundary edges whose outward normal points up and whose two end
bins have an *empty bin inside the drum* directly above them are the upper edges — edges
along the drum wall are not free surface. Their vertices, ordered in x, are smoothed by a
centred moving average of ``smooth`` points. Accuracy: the bin centres of the top
occupied bins, about ±half a bin.

Free surface, ``method="packing"``: in each column of bins, scanning down from the top,
the height where the packing fraction first reaches ``level`` (linear interpolation
between bin centres); columns whose top bin inside the drum is already at the level (the
bed touches the wall there) have no free surface. The default level is half the bulk
packing fraction (the 95th percentile of the occupied bins). For a sharp bed surface the
interpolated crossing is within 1/12 of a bin of it.

Equilibrium surface (the reference's Algorithm 2): ``n`` points equally spaced on the
chord from head to toe (end points excluded); a common anchor just beyond the drum wall
opposite the chord (at ``1 + beyond`` drum radii from the axis, on the line from the
chord's middle through the axis); along each line from the anchor through a chord point,
across the whole bed, the point of minimum speed ``|v|`` of the bilinearly interpolated
velocity (the vector is interpolated, then its norm taken, so a sign change of the velocity
is found between bin centres: exact for a piecewise-linear field), refined analytically
between samples spaced a tenth of a bin. A line whose minimum falls on the edge of its
data (the first or last sample with data: no interior minimum) does not resolve the surface
and is left out. The points are smoothed like the free surface.

Centre of circulation: the zero of the bilinearly interpolated (x, z) velocity. Cells
where both components change sign are solved by Newton's method; of several roots, the one
nearest the equilibrium surface is taken. Without a root, the point of minimum speed along
the equilibrium surface is returned and ``attrs["method"]`` says so.
"""

from __future__ import annotations

import numpy as np
import xarray as xr
from scipy import ndimage
from scipy.spatial import Delaunay

from granflow.errors import FeatureError

from ._geometry import Field, Polyline, bilinear, circle_exit, moving_average, steady_field

__all__ = [
    "free_surface",
    "equilibrium_surface",
    "head_and_toe",
    "centre_of_circulation",
]


def _points_dataset(
    points: np.ndarray, feature: str, attrs: dict, extra: dict | None = None
) -> xr.Dataset:
    n = points.shape[0]
    data = {
        "x": ("point", points[:, 0], {"units": "m", "long_name": f"{feature.replace('_', ' ')} x"}),
        "z": ("point", points[:, 1], {"units": "m", "long_name": f"{feature.replace('_', ' ')} z"}),
    }
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    data["arc_length"] = ("point", arc, {"units": "m", "long_name": "arc length from the head end"})
    for k, v in (extra or {}).items():
        data[k] = v
    ds = xr.Dataset(data, coords={"point": ("point", np.arange(n))})
    ds.attrs.update({"feature": feature, **attrs})
    return ds


def _orient_head_first(points: np.ndarray) -> np.ndarray:
    """Order by x, then put the higher end first."""
    pts = points[np.lexsort((-points[:, 1], points[:, 0]))]
    if pts[-1, 1] > pts[0, 1]:
        pts = pts[::-1]
    return pts


def _main_bed(field: Field) -> np.ndarray:
    occ = field.occupied
    if not occ.any():
        raise FeatureError(
            "no occupied bins: no bin inside the drum has a mean count >= min_count; the "
            "bed is empty or min_count too high (lower min_count, or check the frames "
            "selected)"
        )
    labels, nlab = ndimage.label(occ, structure=np.ones((3, 3), dtype=bool))
    if nlab > 1:
        sizes = ndimage.sum(occ, labels, index=np.arange(1, nlab + 1))
        occ = labels == (1 + int(np.argmax(sizes)))
    return occ


def _occupied_surface(field: Field) -> np.ndarray:
    occ = _main_bed(field)
    ii, kk = np.nonzero(occ)
    if ii.size < 3:
        raise FeatureError(
            f"free_surface: only {ii.size} occupied bin(s) in the bed; the Delaunay method "
            "needs at least 3 (smaller bins or more frames)"
        )
    pts = np.stack([field.x[ii], field.z[kk]], axis=1)
    try:
        tri = Delaunay(pts)
    except Exception as exc:  # noqa: BLE001 - qhull raises its own error class for collinear points
        raise FeatureError(
            f"free_surface: the {ii.size} occupied bins are collinear; no bed to bound "
            f"({exc.__class__.__name__})"
        ) from None
    simp = tri.simplices
    P = pts[simp]  # (nt, 3, 2)
    edges_len = np.stack([np.hypot(*(P[:, (a + 1) % 3] - P[:, a]).T) for a in range(3)], axis=1)
    keep = edges_len.max(axis=1) <= 1.5 * field.bin_size * (1 + 1e-9)
    simp = simp[keep]
    # boundary edges: used by exactly one kept triangle
    e = np.concatenate([simp[:, [0, 1]], simp[:, [1, 2]], simp[:, [2, 0]]])
    third = np.concatenate([simp[:, 2], simp[:, 0], simp[:, 1]])
    key = np.sort(e, axis=1)
    uniq, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    once = cnt[inv.ravel()] == 1
    e, third = e[once], third[once]
    a, b, c = pts[e[:, 0]], pts[e[:, 1]], pts[third]
    d = b - a
    nrm = np.stack([-d[:, 1], d[:, 0]], axis=1)
    flip = np.sum((c - a) * nrm, axis=1) > 0
    nrm[flip] *= -1
    up = nrm[:, 1] > 1e-9 * np.hypot(nrm[:, 0], nrm[:, 1])
    # the bin directly above each end must be inside the drum and empty
    nz = field.z.size
    ka, kb = kk[e[:, 0]], kk[e[:, 1]]
    ia, ib = ii[e[:, 0]], ii[e[:, 1]]

    def free_above(i, k):
        ok = k + 1 < nz
        kk1 = np.minimum(k + 1, nz - 1)
        return ok & field.inside[i, kk1] & ~occ[i, kk1]

    upper = up & free_above(ia, ka) & free_above(ib, kb)
    verts = np.unique(e[upper].ravel())
    if verts.size < 2:
        raise FeatureError(
            "free_surface: the bed has no upper boundary with empty bins above it (the bed "
            "fills the drum, or the grid ends at the bed top); method='occupied' needs "
            "empty bins inside the drum above the bed"
        )
    return _orient_head_first(pts[verts])


def _bulk_packing(field: Field) -> float:
    if field.packing is None:
        raise FeatureError(
            "free_surface(method='packing'): the Dataset has no 'packing_fraction' (it "
            "needs particle radii); use method='occupied'"
        )
    vals = field.packing[_main_bed(field)]
    vals = vals[np.isfinite(vals) & (vals > 0)]
    if vals.size == 0:
        raise FeatureError(
            "free_surface(method='packing'): the packing fraction is 0 in every "
            "occupied bin; use method='occupied'"
        )
    return float(np.quantile(vals, 0.95))


def _packing_surface(field: Field, level: float) -> np.ndarray:
    phi = field.packing
    z = field.z
    pts = []
    for i in range(field.x.size):
        ins = np.flatnonzero(field.inside[i])
        if ins.size < 2:
            continue
        col = phi[i]
        top = ins[-1]
        if col[top] >= level:
            continue  # bed against the wall: no free surface in this column
        for k in range(top - 1, ins[0] - 1, -1):
            if col[k] >= level and field.inside[i, k + 1]:
                zc = z[k] + (col[k] - level) / (col[k] - col[k + 1]) * (z[k + 1] - z[k])
                pts.append((field.x[i], zc))
                break
    if len(pts) < 2:
        raise FeatureError(
            f"free_surface(method='packing'): fewer than 2 columns cross the level "
            f"{level:.3g}; the bed is empty or fills the drum (check level)"
        )
    return _orient_head_first(np.asarray(pts))


def free_surface(
    ds: xr.Dataset,
    method: str = "occupied",
    *,
    smooth: int | None = None,
    min_count: float | None = None,
    level: float | None = None,
    inside_only: bool = True,
) -> xr.Dataset:
    """The free surface of the bed: its upper boundary in the (x, z) plane.

    Parameters
    ----------
    ds : xarray.Dataset
        Fields of one run (granflow contract: ``bead_count``; ``packing_fraction`` for
        ``method="packing"``; attrs ``drum_radius``, ``bead_diameter``).
    method : {"occupied", "packing"}
        ``"occupied"``: upper edges of the Delaunay triangulation of the occupied bin
        centres (the reference's method). ``"packing"``: the iso-line of the packing
        fraction at ``level``. See the module docstring.
    smooth : int, optional
        Odd window (points) of the centred moving average applied to the points; 1: none.
        Default 5 for ``"occupied"`` (a staircase of bin centres), 3 for ``"packing"``.
    min_count : float, optional
        A bin is occupied when its mean count per time entry is at least this; default 5 %
        of a full bin's mean count (see :func:`steady_field`).
    level : float, optional
        Packing fraction of the iso-line; default half the bulk packing fraction.
    inside_only : bool
        Use only bins entirely inside the drum (the contract's ``inside``).

    Returns
    -------
    xarray.Dataset
        ``x``, ``z``, ``arc_length`` (m) on dim ``point``, head end first; attrs
        ``feature="free_surface"``, ``method``, ``level``.

    Raises
    ------
    FeatureError
        Empty bed, no empty bins above the bed, too few points, no packing fraction.

    Examples
    --------
    >>> fs = free_surface(ds)                         # doctest: +SKIP
    >>> float(fs.z.max())                             # the head height, m  # doctest: +SKIP
    """
    if method not in ("occupied", "packing"):
        raise FeatureError(
            f"free_surface: method must be 'occupied' or 'packing', received {method!r}"
        )
    if smooth is None:
        smooth = 5 if method == "occupied" else 3
    field = steady_field(
        ds, who="free_surface", min_count=min_count, inside_only=inside_only, need_velocity=False
    )
    attrs = {
        "method": method,
        "smooth": int(smooth),
        "min_count": "5% of a full bin" if min_count is None else float(min_count),
    }
    if method == "occupied":
        pts = _occupied_surface(field)
    else:
        lev = _bulk_packing(field) * 0.5 if level is None else float(level)
        if not 0 < lev < 1:
            raise FeatureError(f"free_surface: level must lie in (0, 1), received {lev}")
        pts = _packing_surface(field, lev)
        attrs["level"] = lev
    pts = moving_average(pts, smooth)
    return _points_dataset(pts, "free_surface", attrs)


def head_and_toe(free: xr.Dataset) -> xr.Dataset:
    """Head (highest point) and toe (lowest point) of a free surface.

    Parameters
    ----------
    free : xarray.Dataset
        A free surface from :func:`free_surface`.

    Returns
    -------
    xarray.Dataset
        ``x``, ``z`` (m) on dim ``point`` with coords ``["head", "toe"]``.
    """
    x = np.asarray(free["x"].values, dtype=float)
    z = np.asarray(free["z"].values, dtype=float)
    ok = np.isfinite(x) & np.isfinite(z)
    if ok.sum() < 2:
        raise FeatureError(
            f"head_and_toe: the surface has {int(ok.sum())} finite point(s); need at least 2"
        )
    x, z = x[ok], z[ok]
    h, t = int(np.argmax(z)), int(np.argmin(z))
    ds = xr.Dataset(
        {
            "x": ("point", [x[h], x[t]], {"units": "m", "long_name": "x"}),
            "z": ("point", [z[h], z[t]], {"units": "m", "long_name": "z"}),
        },
        coords={"point": ["head", "toe"]},
    )
    ds.attrs["feature"] = "head_and_toe"
    return ds


def _line_minima(field: Field, anchor: np.ndarray, targets: np.ndarray):
    """Minimum-speed point on each line from ``anchor`` through ``targets`` (m, 2)."""
    vxz = field.velocity[..., [0, 2]]
    vy = field.velocity[..., 1:2]
    step = 0.1 * min(field.dx, field.dz)
    out = np.full((targets.shape[0], 2), np.nan)
    smin = np.full(targets.shape[0], np.nan)
    for q, tgt in enumerate(targets):
        dvec = tgt - anchor
        dvec = dvec / np.hypot(*dvec)
        r_end = circle_exit(anchor[None], dvec[None], field.centre, field.drum_radius)[0]
        if not np.isfinite(r_end):
            continue
        r = np.arange(0.0, r_end + step, step)
        px, pz = anchor[0] + r * dvec[0], anchor[1] + r * dvec[1]
        v = bilinear(field.x, field.z, np.concatenate([vxz, vy], axis=-1), px, pz)
        fin = np.all(np.isfinite(v), axis=1)
        if fin.sum() < 2:
            continue
        best_r, best_s = np.nan, np.inf
        # minimise |v_a + tau (v_b - v_a)|^2 on each finite segment (exact for linear v)
        a, b = v[:-1], v[1:]
        segok = fin[:-1] & fin[1:]
        dv = b - a
        den = np.sum(dv * dv, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            tau = np.where(den > 0, -np.sum(a * dv, axis=1) / den, 0.0)
        tau = np.clip(np.nan_to_num(tau), 0.0, 1.0)
        vm = a + tau[:, None] * dv
        sp = np.sqrt(np.sum(vm * vm, axis=1))
        sp[~segok] = np.inf
        k = int(np.argmin(sp))
        # a minimum on the first or last segment with data is the edge of the data, not
        # an interior minimum of |v|: the surface is not resolved on this line
        edge = (
            (k == 0 or not segok[k - 1])
            and tau[k] == 0.0
            or (k == len(sp) - 1 or not segok[k + 1])
            and tau[k] == 1.0
        )
        if np.isfinite(sp[k]) and not edge:
            best_s = sp[k]
            best_r = r[k] + tau[k] * (r[k + 1] - r[k])
        if np.isfinite(best_r):
            out[q] = anchor + best_r * dvec
            smin[q] = best_s
    return out, smin


def equilibrium_surface(
    ds: xr.Dataset,
    n: int = 50,
    smooth: int = 5,
    *,
    free: xr.Dataset | None = None,
    beyond: float = 0.05,
    min_count: float | None = None,
    static_speed: float = 1e-6,
    inside_only: bool = True,
) -> xr.Dataset:
    """The equilibrium surface by the reference's Algorithm 2 (minimum speed on lines).

    Parameters
    ----------
    ds : xarray.Dataset
        Fields of one run (``bead_count``, ``velocity``; attrs ``drum_radius``,
        ``bead_diameter``).
    n : int
        Number of lines (points), equally spaced on the chord from head to toe.
    smooth : int
        Odd window of the centred moving average of the points (1: none).
    free : xarray.Dataset, optional
        The free surface giving head and toe; default ``free_surface(ds)``.
    beyond : float
        The anchor of the lines lies ``(1 + beyond)`` drum radii from the axis.
    min_count : float, optional
        Bins with a smaller mean count are treated as empty (default as
        :func:`free_surface`).
    static_speed : float
        m s-1. A bed whose largest bin speed is at most this is static: no equilibrium
        surface (FeatureError).
    inside_only : bool
        Use only bins entirely inside the drum.

    Returns
    -------
    xarray.Dataset
        ``x``, ``z``, ``arc_length`` (m), ``speed`` (m s-1, the minimum speed on each
        line), ``x_raw``, ``z_raw`` (unsmoothed) on dim ``point``, head end first; lines
        without data or without an interior minimum are left out (so there may be fewer
        than ``n`` points).
        attrs ``feature="equilibrium_surface"``, ``anchor_x``, ``anchor_z``.

    Raises
    ------
    FeatureError
        Empty or static bed, fewer than 3 lines with data, bad ``n`` or ``smooth``.
    """
    if int(n) < 3:
        raise FeatureError(f"equilibrium_surface: n must be at least 3 lines, received {n}")
    field = steady_field(
        ds, who="equilibrium_surface", min_count=min_count, inside_only=inside_only
    )
    sp = field.speed
    if not np.any(np.isfinite(sp)):
        raise FeatureError(
            "equilibrium_surface: no occupied bin has a velocity; the bed is "
            "empty (or min_count too high)"
        )
    vmax = float(np.nanmax(sp))
    if vmax <= static_speed:
        raise FeatureError(
            f"equilibrium_surface: the bed is static (largest bin speed {vmax:.3g} m/s <= "
            f"static_speed = {static_speed:g} m/s): there is no flowing layer to bound"
        )
    if free is None:
        free = free_surface(ds, min_count=min_count, inside_only=inside_only)
    ht = head_and_toe(free)
    head = np.array([float(ht.x[0]), float(ht.z[0])])
    toe = np.array([float(ht.x[1]), float(ht.z[1])])
    frac = np.arange(1, n + 1) / (n + 1)
    targets = head + frac[:, None] * (toe - head)
    mid = 0.5 * (head + toe)
    away = field.centre - mid
    if np.hypot(*away) < 1e-12 * field.drum_radius:
        chord = toe - head
        away = np.array([chord[1], -chord[0]])
        if away[1] > 0:
            away = -away
    away = away / np.hypot(*away)
    anchor = field.centre + (1.0 + beyond) * field.drum_radius * away
    raw, smin = _line_minima(field, anchor, targets)
    good = np.all(np.isfinite(raw), axis=1)
    if good.sum() < 3:
        raise FeatureError(
            f"equilibrium_surface: only {int(good.sum())} of {n} lines cross the bed's "
            "velocity data; need at least 3 (the bed is too small for the bins)"
        )
    pts = moving_average(raw[good], smooth)
    sm = np.full_like(raw, np.nan)
    sm[good] = pts
    out = _points_dataset(
        pts,
        "equilibrium_surface",
        {
            "n": int(n),
            "smooth": int(smooth),
            "anchor_x": float(anchor[0]),
            "anchor_z": float(anchor[1]),
            "beyond": float(beyond),
        },
        extra={
            "speed": (
                "point",
                smin[good],
                {"units": "m s-1", "long_name": "minimum speed on the line"},
            ),
            "x_raw": ("point", raw[good, 0], {"units": "m", "long_name": "unsmoothed x"}),
            "z_raw": ("point", raw[good, 1], {"units": "m", "long_name": "unsmoothed z"}),
        },
    )
    return out


def both_surfaces(
    ds: xr.Dataset,
    free: xr.Dataset | None,
    equilibrium: xr.Dataset | None,
    *,
    normal_to: str,
    who: str,
    min_count: float | None,
    inside_only: bool,
) -> tuple[xr.Dataset, xr.Dataset]:
    """The free and equilibrium surfaces of ``ds``, computing those not given.

    ``normal_to`` (the surface a caller measures across) is checked here, once for the
    analyses that need both surfaces (:func:`~granflow.features.slices`,
    :func:`~granflow.features.rising_flux`); ``who`` names the caller in the message.
    """
    if normal_to not in ("free", "equilibrium"):
        raise FeatureError(
            f"{who}: normal_to must be 'free' or 'equilibrium', received {normal_to!r}"
        )
    if free is None:
        free = free_surface(ds, min_count=min_count, inside_only=inside_only)
    if equilibrium is None:
        equilibrium = equilibrium_surface(
            ds, free=free, min_count=min_count, inside_only=inside_only
        )
    return free, equilibrium


def _newton_cells(x, z, vx, vz):
    """Zeros of the bilinear interpolant of (vx, vz) in every candidate cell."""
    roots = []
    # candidate cells (vectorised screen): four finite corners, both components change sign
    cxs = np.stack([vx[:-1, :-1], vx[1:, :-1], vx[:-1, 1:], vx[1:, 1:]])
    czs = np.stack([vz[:-1, :-1], vz[1:, :-1], vz[:-1, 1:], vz[1:, 1:]])
    with np.errstate(invalid="ignore"):
        cand = (
            np.all(np.isfinite(cxs), axis=0)
            & np.all(np.isfinite(czs), axis=0)
            & (cxs.min(axis=0) <= 0)
            & (cxs.max(axis=0) >= 0)
            & (czs.min(axis=0) <= 0)
            & (czs.max(axis=0) >= 0)
        )
    for i, k in zip(*np.nonzero(cand)):
        cx = vx[i : i + 2, k : k + 2]
        cz = vz[i : i + 2, k : k + 2]
        t, s = 0.5, 0.5
        for _ in range(30):
            f = np.array(
                [
                    (1 - t) * (1 - s) * cx[0, 0]
                    + t * (1 - s) * cx[1, 0]
                    + (1 - t) * s * cx[0, 1]
                    + t * s * cx[1, 1],
                    (1 - t) * (1 - s) * cz[0, 0]
                    + t * (1 - s) * cz[1, 0]
                    + (1 - t) * s * cz[0, 1]
                    + t * s * cz[1, 1],
                ]
            )
            J = np.array(
                [
                    [
                        (1 - s) * (cx[1, 0] - cx[0, 0]) + s * (cx[1, 1] - cx[0, 1]),
                        (1 - t) * (cx[0, 1] - cx[0, 0]) + t * (cx[1, 1] - cx[1, 0]),
                    ],
                    [
                        (1 - s) * (cz[1, 0] - cz[0, 0]) + s * (cz[1, 1] - cz[0, 1]),
                        (1 - t) * (cz[0, 1] - cz[0, 0]) + t * (cz[1, 1] - cz[1, 0]),
                    ],
                ]
            )
            det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
            if abs(det) < 1e-300:
                break
            dt = (J[1, 1] * f[0] - J[0, 1] * f[1]) / det
            ds_ = (-J[1, 0] * f[0] + J[0, 0] * f[1]) / det
            t, s = t - dt, s - ds_
            if abs(dt) + abs(ds_) < 1e-13:
                break
        if -1e-9 <= t <= 1 + 1e-9 and -1e-9 <= s <= 1 + 1e-9 and np.all(np.isfinite([t, s])):
            roots.append((x[i] + t * (x[i + 1] - x[i]), z[k] + s * (z[k + 1] - z[k])))
    return np.asarray(roots).reshape(-1, 2)


def _distance_to_polyline(p: np.ndarray, line: np.ndarray) -> np.ndarray:
    A, B = line[:-1], line[1:]
    E = B - A
    L2 = np.maximum(np.sum(E * E, axis=1), 1e-300)
    out = np.empty(p.shape[0])
    for q in range(p.shape[0]):
        t = np.clip(np.sum((p[q] - A) * E, axis=1) / L2, 0, 1)
        proj = A + t[:, None] * E
        out[q] = np.min(np.hypot(*(proj - p[q]).T))
    return out


def centre_of_circulation(
    ds: xr.Dataset,
    *,
    equilibrium: xr.Dataset | None = None,
    min_count: float | None = None,
    inside_only: bool = True,
) -> xr.Dataset:
    """The centre of circulation: the stationary point of the bed.

    Parameters
    ----------
    ds : xarray.Dataset
        Fields of one run.
    equilibrium : xarray.Dataset, optional
        The equilibrium surface (default :func:`equilibrium_surface`); of several zeros of
        the velocity the one nearest it is taken.
    min_count, inside_only
        As for :func:`free_surface`.

    Returns
    -------
    xarray.Dataset
        Scalars ``x``, ``z`` (m) and ``speed`` (m s-1, the interpolated speed there; 0 at a
        true zero); attrs ``feature="centre_of_circulation"``, ``method`` ("zero" or
        "minimum speed on the equilibrium surface"), ``n_roots``.
    """
    field = steady_field(
        ds, who="centre_of_circulation", min_count=min_count, inside_only=inside_only
    )
    if equilibrium is None:
        equilibrium = equilibrium_surface(ds, min_count=min_count, inside_only=inside_only)
    eq = np.stack([equilibrium["x"].values, equilibrium["z"].values], axis=1)
    eq = eq[np.all(np.isfinite(eq), axis=1)]
    vx, vz = field.velocity[..., 0], field.velocity[..., 2]
    roots = _newton_cells(field.x, field.z, vx, vz)
    method = "zero"
    if roots.shape[0]:
        dist = _distance_to_polyline(roots, eq) if eq.shape[0] >= 2 else np.zeros(len(roots))
        p = roots[int(np.argmin(dist))]
        speed = 0.0
    else:
        method = "minimum speed on the equilibrium surface"
        line = Polyline(eq)
        sig = np.linspace(0, line.length, 400)
        pts = line.at(sig)
        spd = np.sqrt(
            np.sum(bilinear(field.x, field.z, field.velocity, pts[:, 0], pts[:, 1]) ** 2, axis=1)
        )
        if not np.any(np.isfinite(spd)):
            p, speed = np.array([np.nan, np.nan]), np.nan
        else:
            k = int(np.nanargmin(spd))
            p, speed = pts[k], float(spd[k])
    out = xr.Dataset(
        {
            "x": ((), float(p[0]), {"units": "m", "long_name": "centre of circulation x"}),
            "z": ((), float(p[1]), {"units": "m", "long_name": "centre of circulation z"}),
            "speed": (
                (),
                float(speed),
                {"units": "m s-1", "long_name": "interpolated speed at the centre"},
            ),
        }
    )
    out.attrs.update(feature="centre_of_circulation", method=method, n_roots=int(len(roots)))
    return out
