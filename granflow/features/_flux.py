"""Rising flux through the line through the centre of circulation (thesis §7.3.1, eq 7.5).

GDR MiDi (2004) relate the dynamic angle of repose to the scaled rising flux

    Q_u = <v_t> h_u / (d sqrt(g d)),

where ``h_u`` is the thickness of the rising layer along the line through the centre of
circulation and ``<v_t>`` the mean velocity along the surface there. The line passes
through the centre of circulation perpendicular to the chosen surface (``normal_to``; by
default the free surface, as in GDR MiDi's measurement at the drum centre). Below the
centre it crosses the rising layer down to the drum wall: ``h_u`` is that distance
(geometric, to the wall circle), and ``<v_t>`` the line average of the velocity component
along the uphill tangent. Above the centre it crosses the flowing layer up to the free
surface: the falling flux ``Q_d`` is measured the same way with the downhill tangent. In a
steady drum the two balance (mass conservation across the line), a check on the data.

Line averages use the samples (a tenth of a bin apart) where the bilinear interpolation
has data. Next to the wall about a bin has none (bins crossing the wall are masked); there
the rising layer's profile is extended by the straight line fitted to the last bin side of
data (it turns nearly rigidly with the drum), and the fraction of the segment that had data
is reported as ``coverage_rising``. Without the extension the fastest part of the rising
layer would be left out and Q_u biased low (by 6 % on the synthetic drum of the tests).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from granflow.errors import FeatureError

from ._geometry import Polyline, bilinear, circle_exit, ray_polyline, steady_field
from ._surfaces import both_surfaces, centre_of_circulation

__all__ = ["rising_flux"]


def _line_mean(field, p, direction, length, tangent, extrapolate=False):
    """Line average of v.tangent from p over ``length``; returns (mean, coverage).

    With ``extrapolate``, a run of samples without data at the far end (next to the drum
    wall) is filled by the straight line fitted to the last bin side of data (the rising
    layer turns nearly rigidly there, a linear profile).
    """
    step = 0.1 * min(field.dx, field.dz)
    m = max(int(np.ceil(length / step)), 10)
    a = (np.arange(m) + 0.5) / m
    px, pz = p[0] + a * length * direction[0], p[1] + a * length * direction[1]
    v = bilinear(field.x, field.z, field.velocity, px, pz)
    fin = np.all(np.isfinite(v), axis=1)
    if fin.sum() == 0:
        return np.nan, 0.0
    vt = v[:, 0] * tangent[0] + v[:, 2] * tangent[1]
    cover = float(fin.mean())
    if extrapolate and not fin[-1]:
        last = int(np.flatnonzero(fin)[-1])
        dist = a * length
        fit = fin & (dist >= dist[last] - field.bin_size)
        if fit.sum() >= 3:
            slope, icpt = np.polyfit(dist[fit], vt[fit], 1)
            tail = np.arange(m) > last
            vt = vt.copy()
            vt[tail] = icpt + slope * dist[tail]
            fin = fin | tail
    return float(np.mean(vt[fin])), cover


def rising_flux(
    ds: xr.Dataset,
    *,
    normal_to: str = "free",
    free: xr.Dataset | None = None,
    equilibrium: xr.Dataset | None = None,
    centre: xr.Dataset | None = None,
    min_count: float | None = None,
    inside_only: bool = True,
) -> xr.Dataset:
    """Scaled rising flux ``Q_u`` (and the falling flux ``Q_d``) through the centre of circulation.

    Parameters
    ----------
    ds : xarray.Dataset
        Fields of one run (granflow contract).
    normal_to : {"free", "equilibrium"}
        The line is perpendicular to this surface where it passes the centre.
    free, equilibrium, centre : xarray.Dataset, optional
        Precomputed features; defaults from :func:`free_surface`,
        :func:`equilibrium_surface`, :func:`centre_of_circulation`.
    min_count, inside_only
        As for :func:`free_surface`.

    Returns
    -------
    xarray.Dataset
        Scalars ``rising_flux`` (Q_u, 1), ``rising_thickness`` (h_u, m),
        ``rising_velocity`` (<v_t> uphill, m s-1), ``falling_flux`` (Q_d),
        ``falling_thickness``, ``falling_velocity``, ``coverage_rising``,
        ``coverage_falling`` (fraction of the line with data), and the line's direction
        ``normal_x``, ``normal_z`` (pointing down, into the rising layer).

    Raises
    ------
    FeatureError
        When the centre of circulation is undefined (NaN) or outside the drum.
    """
    field = steady_field(ds, who="rising_flux", min_count=min_count, inside_only=inside_only)
    free, equilibrium = both_surfaces(
        ds,
        free,
        equilibrium,
        normal_to=normal_to,
        who="rising_flux",
        min_count=min_count,
        inside_only=inside_only,
    )
    if centre is None:
        centre = centre_of_circulation(
            ds, equilibrium=equilibrium, min_count=min_count, inside_only=inside_only
        )
    c = np.array([float(centre["x"]), float(centre["z"])])
    if not np.all(np.isfinite(c)):
        raise FeatureError(
            "rising_flux: the centre of circulation is undefined (NaN): no "
            "stationary point was found in the bed"
        )
    if np.hypot(*(c - field.centre)) >= field.drum_radius:
        raise FeatureError(
            f"rising_flux: the centre of circulation {c.tolist()} m lies outside the drum"
        )
    surf = free if normal_to == "free" else equilibrium
    line = Polyline(np.stack([surf["x"].values, surf["z"].values], axis=1))
    if line.points.shape[0] < 2:
        raise FeatureError(f"rising_flux: the {normal_to} surface has fewer than 2 points")
    # tangent of the chosen surface at its point nearest the centre
    sig = np.linspace(0, line.length, 2000)
    pts = line.at(sig)
    k = int(np.argmin(np.hypot(*(pts - c).T)))
    # downhill tangent (head to toe), over +-4 bins: the line's direction must not follow
    # the staircase of an occupied-bin surface
    t = line.tangent(sig[k], 4 * field.bin_size)
    down = np.array([-t[1], t[0]])
    if down[1] > 0:
        down = -down
    h_u = float(circle_exit(c[None], down[None], field.centre, field.drum_radius)[0])
    v_u, cov_u = _line_mean(field, c, down, h_u, -t, extrapolate=True)
    up = -down
    fl = Polyline(np.stack([free["x"].values, free["z"].values], axis=1))
    r, _ = ray_polyline(c[None], up[None], fl)
    h_d = float(r[0])
    if np.isfinite(h_d) and h_d > 0:
        v_d, cov_d = _line_mean(field, c, up, h_d, t)
    else:
        v_d, cov_d = np.nan, 0.0
    scale = field.bead_diameter * np.sqrt(field.gravity * field.bead_diameter)

    def sc(value, units, long_name):
        return ((), float(value), {"units": units, "long_name": long_name})

    out = xr.Dataset(
        {
            "rising_flux": sc(v_u * h_u / scale, "1", "scaled rising flux Q_u"),
            "rising_thickness": sc(h_u, "m", "rising layer thickness h_u"),
            "rising_velocity": sc(v_u, "m s-1", "mean uphill velocity in the rising layer"),
            "falling_flux": sc(v_d * h_d / scale, "1", "scaled falling flux Q_d on the same line"),
            "falling_thickness": sc(h_d, "m", "flowing layer thickness on the same line"),
            "falling_velocity": sc(v_d, "m s-1", "mean downhill velocity in the flowing layer"),
            "coverage_rising": sc(cov_u, "1", "fraction of the rising segment with data"),
            "coverage_falling": sc(cov_d, "1", "fraction of the falling segment with data"),
            "normal_x": sc(down[0], "1", "line direction (down), x"),
            "normal_z": sc(down[1], "1", "line direction (down), z"),
            "centre_x": sc(c[0], "m", "centre of circulation x"),
            "centre_z": sc(c[1], "m", "centre of circulation z"),
        }
    )
    out.attrs.update(feature="rising_flux", normal_to=normal_to)
    return out
