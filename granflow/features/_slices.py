"""Slices through the flowing layer: thickness, tangential velocity, scaled flux (ch. 7).

The flowing layer lies between the equilibrium surface (below) and the free surface
(above). Following the reference (§7.2, after Govender et al. 2016), ``n`` slices are taken
at equal arc-length spacing through the middle ``(100 - 2 s)`` % of the layer: ``s`` % is
left out at the head end and at the toe end of the chosen surface (``normal_to``), and the
slices are perpendicular to that surface. Along each slice, from the chosen surface to its
crossing with the other one:

* thickness ``h`` (m), the length of the slice;
* ``<v_t>``, the line average of the velocity component normal to the slice, i.e. along
  the surface's tangent, positive downhill (from head to toe);
* ``<|v|>``, the line average of the speed (the norm of the 3-D bin velocity);
* the scaled fluxes ``Q* = <v_t> h / (d sqrt(g d))`` and
  ``Q*_tot = <|v|> h / (d sqrt(g d))`` (eqs 7.1-7.2);
* the local repose angles: the angles from the horizontal of the tangents to the free and
  to the equilibrium surface where the slice meets them (positive when the surface falls
  from head to toe).

The velocity is interpolated bilinearly from the bin centres (``_geometry.bilinear``) on
samples spaced a tenth of a bin; the line averages use the samples with data and are NaN
when fewer than half of them have it. Tangents are central differences over two bin sides
of arc length either side.

Degenerate slices: a slice that misses the other surface, or whose surfaces cross
(negative thickness), is NaN throughout; a slice thinner than ``min_thickness`` keeps its
thickness but its velocities and fluxes are NaN, and ``resolved`` is False. The default is
two bin sides: where the shear rate jumps across the equilibrium surface (a thin, fast
layer over a slow bed), linear interpolation between bin centres places the zero of the
velocity up to one bin off (the bound ``B (f - f / (f + r (1 - f)))`` tends to B as the
shear-rate ratio r grows), so a layer thinner than two bins is not resolved; a thin layer
is measured about one bin thick whatever its true thickness.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from granflow.errors import FeatureError

from ._geometry import Polyline, bilinear, ray_polyline, steady_field
from ._surfaces import both_surfaces

__all__ = ["slices", "ALLOWED_S"]

ALLOWED_S = (10, 20, 30, 40)


def _polyline(surface: xr.Dataset, name: str) -> Polyline:
    if not isinstance(surface, xr.Dataset) or "x" not in surface or "z" not in surface:
        raise FeatureError(
            f"slices: {name} must be a surface Dataset with 'x' and 'z' "
            f"(granflow.features.{name}_surface), received {type(surface).__name__}"
        )
    line = Polyline(np.stack([surface["x"].values, surface["z"].values], axis=1))
    if line.points.shape[0] < 2:
        raise FeatureError(f"slices: the {name} surface has fewer than 2 finite points")
    return line


def _repose(t: np.ndarray) -> np.ndarray:
    """Angle (deg) from the horizontal of a head-to-toe tangent, positive when falling."""
    return np.degrees(np.arctan2(-t[..., 1], np.abs(t[..., 0])))


def slices(
    ds: xr.Dataset,
    s: int = 10,
    n: int = 20,
    normal_to: str = "free",
    *,
    free: xr.Dataset | None = None,
    equilibrium: xr.Dataset | None = None,
    min_thickness: float | None = None,
    min_count: float | None = None,
    inside_only: bool = True,
) -> xr.Dataset:
    """Thickness, velocity and scaled flux along slices through the flowing layer.

    Parameters
    ----------
    ds : xarray.Dataset
        Fields of one run (granflow contract; attrs ``bead_diameter``, ``drum_radius``,
        ``gravity``).
    s : {10, 20, 30, 40}
        Percentage of the layer left out at each end: the slices span the middle
        ``100 - 2 s`` %.
    n : int
        Number of slices (equally spaced in arc length, both ends of the span included).
    normal_to : {"free", "equilibrium"}
        The surface the slices are perpendicular to.
    free, equilibrium : xarray.Dataset, optional
        Precomputed surfaces; default :func:`free_surface` and
        :func:`equilibrium_surface` with their defaults.
    min_thickness : float, optional
        m. Thinner slices are unresolved (velocity and flux NaN); default two bin sides
        (see the module docstring).
    min_count, inside_only
        As for :func:`free_surface`.

    Returns
    -------
    xarray.Dataset
        On dim ``slice``: ``x0, z0`` (start, on the chosen surface), ``x1, z1`` (end),
        ``tangent_x, tangent_z``, ``thickness`` (m), ``velocity_tangential``,
        ``speed`` (m s-1), ``flux``, ``flux_total`` (1; Q* and Q*_tot),
        ``repose_free``, ``repose_equilibrium`` (degree), ``resolved`` (bool); coord
        ``arc_fraction``; attrs ``s``, ``n``, ``normal_to``, ``bead_diameter``, ``gravity``.

    Raises
    ------
    FeatureError
        Bad ``s``, ``n`` or ``normal_to``; surfaces that cannot be computed.

    Examples
    --------
    >>> sl = slices(ds, s=10, n=20, normal_to="free")     # doctest: +SKIP
    >>> sl.flux.plot.line(x="thickness")                  # doctest: +SKIP
    """
    if s not in ALLOWED_S:
        raise FeatureError(
            f"slices: s must be one of {ALLOWED_S} (% left out at each end), received {s!r}"
        )
    if int(n) < 1:
        raise FeatureError(f"slices: n must be a positive number of slices, received {n}")
    field = steady_field(ds, who="slices", min_count=min_count, inside_only=inside_only)
    free, equilibrium = both_surfaces(
        ds,
        free,
        equilibrium,
        normal_to=normal_to,
        who="slices",
        min_count=min_count,
        inside_only=inside_only,
    )
    fl, el = _polyline(free, "free"), _polyline(equilibrium, "equilibrium")
    chosen, other = (fl, el) if normal_to == "free" else (el, fl)
    d, g = field.bead_diameter, field.gravity
    bsz = field.bin_size
    hmin = 2.0 * bsz if min_thickness is None else float(min_thickness)

    n = int(n)
    frac = np.array([0.5]) if n == 1 else s / 100 + (1 - 2 * s / 100) * np.arange(n) / (n - 1)
    sig = frac * chosen.length
    p0 = chosen.at(sig)
    t = chosen.tangent(sig, 2 * bsz)
    nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)
    # into the layer: down from the free surface, up from the equilibrium surface
    want_down = normal_to == "free"
    flip = (nrm[:, 1] > 0) if want_down else (nrm[:, 1] < 0)
    nrm[flip] *= -1
    r, s_other = ray_polyline(p0, nrm, other)
    p1 = p0 + r[:, None] * nrm

    vt = np.full(n, np.nan)
    spd = np.full(n, np.nan)
    step = 0.1 * min(field.dx, field.dz)
    for q in range(n):
        if not np.isfinite(r[q]):
            continue
        m = max(int(np.ceil(r[q] / step)), 10)
        a = (np.arange(m) + 0.5) / m  # midpoints: the line average
        px, pz = p0[q, 0] + a * r[q] * nrm[q, 0], p0[q, 1] + a * r[q] * nrm[q, 1]
        v = bilinear(field.x, field.z, field.velocity, px, pz)
        fin = np.all(np.isfinite(v), axis=1)
        if fin.sum() < 0.5 * m or r[q] < hmin:
            continue
        vv = v[fin]
        vt[q] = np.mean(vv[:, 0] * t[q, 0] + vv[:, 2] * t[q, 1])
        spd[q] = np.mean(np.sqrt(np.sum(vv**2, axis=1)))
    resolved = np.isfinite(vt)
    scale = d * np.sqrt(g * d)
    t_other = other.tangent(np.where(np.isfinite(s_other), s_other, 0.0), 2 * bsz)
    t_other[~np.isfinite(s_other)] = np.nan
    t_free, t_eq = (t, t_other) if normal_to == "free" else (t_other, t)

    def v(values, units, long_name):
        return ("slice", values, {"units": units, "long_name": long_name})

    out = xr.Dataset(
        {
            "x0": v(p0[:, 0], "m", f"slice start on the {normal_to} surface, x"),
            "z0": v(p0[:, 1], "m", f"slice start on the {normal_to} surface, z"),
            "x1": v(p1[:, 0], "m", "slice end, x"),
            "z1": v(p1[:, 1], "m", "slice end, z"),
            "tangent_x": v(t[:, 0], "1", "downhill tangent of the surface, x"),
            "tangent_z": v(t[:, 1], "1", "downhill tangent of the surface, z"),
            "thickness": v(r, "m", "flowing layer thickness h"),
            "velocity_tangential": v(vt, "m s-1", "mean tangential velocity <v_t>"),
            "speed": v(spd, "m s-1", "mean speed <|v|>"),
            "flux": v(vt * r / scale, "1", "scaled flux Q* = <v_t> h / (d sqrt(g d))"),
            "flux_total": v(
                spd * r / scale, "1", "scaled total flux Q*_tot = <|v|> h / (d sqrt(g d))"
            ),
            "repose_free": v(_repose(t_free), "degree", "local repose angle of the free surface"),
            "repose_equilibrium": v(
                _repose(t_eq), "degree", "local repose angle of the equilibrium surface"
            ),
            "resolved": v(resolved, "1", "slice thicker than min_thickness with velocity data"),
        },
        coords={
            "slice": ("slice", np.arange(n)),
            "arc_fraction": (
                "slice",
                frac,
                {"units": "1", "long_name": "arc-length fraction from the head"},
            ),
        },
    )
    out.attrs.update(
        feature="slices",
        s=int(s),
        n=n,
        normal_to=normal_to,
        bead_diameter=d,
        gravity=g,
        min_thickness=hmin,
    )
    if "drum_rpm" in ds.attrs:
        out.attrs["drum_rpm"] = float(ds.attrs["drum_rpm"])
    return out
