"""The outcomes of one accuracy run, and what the run cost.

Each outcome is measured on the production part of the run (frames at or after
``settle`` seconds): the fields are pooled over all those frames for the surfaces, the
repose angles, the flowing layer and the surface velocity, and over windows of
``window`` frames for the μ(I) and φ(I) fits. Outcomes are grouped by what they need
(the pooled surfaces, the fits, the contacts, the settling series); a group that fails
leaves its outcomes NaN and records why, so that one unmeasurable quantity never stops
the study.

* ``repose_ellipse``: :func:`granflow.features.dynamic_repose` on the equilibrium
  surface (degree).
* ``repose_linear``: the angle of a straight line fitted by least squares to the
  middle 80 % (in x) of the equilibrium surface (degree). A straight fit and the
  ellipse's major axis differ on a curved (S-shaped) bed; both are reported.
* ``thickness``: the flowing-layer thickness h (m) of the slice (``slices`` with
  ``n = 21``, perpendicular to the free surface) whose free-surface end is closest in x
  to the drum centre.
* ``surface_velocity``: the downhill component of the bin velocity (m s-1) half a bin
  below that point of the free surface (the bin whose centre is nearest).
* ``mu1, mu2, I0``: Jop's law (:func:`granflow.laws.fit_friction`, ``law="jop"``);
  ``phi_max``: the linear φ(I) law (:func:`granflow.laws.fit_packing`); each with its
  95 % confidence interval (``<name>_low``, ``<name>_high``).
* ``coordination``: bead-bead contacts per bead, 2 M / N, averaged over the frames
  (wall contacts are not counted).
* ``overlap_mean``, ``overlap_max``: the bead-bead overlap d - |r_ab| in bead
  diameters, mean over all contacts of all frames and the largest.
* ``settling_time``: the time (s) of the first steady frame of the run's head,
  shoulder and centre-of-mass series (:func:`granflow.features.steady_state`).
"""

from __future__ import annotations

import math
import os

import numpy as np

__all__ = ["OUTCOMES", "INTERVALS", "analyse_run"]

#: outcome -> (units, long name)
OUTCOMES: dict[str, tuple[str, str]] = {
    "repose_ellipse": ("degree", "dynamic angle of repose (ellipse fit)"),
    "repose_linear": ("degree", "dynamic angle of repose (linear fit)"),
    "thickness": ("m", "flowing-layer thickness at the drum centre"),
    "surface_velocity": ("m s-1", "downhill surface velocity at the drum centre"),
    "mu1": ("1", "Jop mu1"),
    "mu2": ("1", "Jop mu2"),
    "I0": ("1", "Jop I0"),
    "phi_max": ("1", "phi_max of the linear phi(I) law"),
    "coordination": ("1", "mean bead-bead coordination number"),
    "overlap_mean": ("1", "mean bead-bead overlap / d"),
    "overlap_max": ("1", "maximum bead-bead overlap / d"),
    "settling_time": ("s", "time to steady state"),
    "cpu_per_second": ("s s-1", "CPU seconds per simulated second"),
}

#: the outcomes that come with a confidence interval
INTERVALS = ("mu1", "mu2", "I0", "phi_max")

# outcome groups: a failure in one sets all its outcomes NaN with one reason
_GROUPS = {
    "surfaces": ("repose_ellipse", "repose_linear", "thickness", "surface_velocity"),
    "friction": ("mu1", "mu2", "I0"),
    "packing": ("phi_max",),
    "contacts": ("coordination", "overlap_mean", "overlap_max"),
    "settling": ("settling_time",),
}


def _surfaces(pooled) -> dict[str, float]:
    from granflow import features

    free = features.free_surface(pooled)
    eq = features.equilibrium_surface(pooled, free=free)
    out = {"repose_ellipse": float(features.dynamic_repose(eq)["repose"])}
    x, z = np.asarray(eq["x"], float), np.asarray(eq["z"], float)
    lo, hi = np.quantile(x, [0.1, 0.9])
    mid = (x >= lo) & (x <= hi)
    if mid.sum() < 3:
        raise ValueError(
            f"linear repose fit: {int(mid.sum())} equilibrium-surface points in "
            "the middle 80 %, need at least 3"
        )
    slope = np.polyfit(x[mid], z[mid], 1)[0]
    out["repose_linear"] = abs(math.degrees(math.atan(slope)))
    sl = features.slices(pooled, s=10, n=21, normal_to="free", free=free, equilibrium=eq)
    x0 = np.asarray(sl["x0"], float)
    # granflow's fields put the drum axis at x = 0 (attrs grid_centre)
    centre_x = float(np.atleast_1d(pooled.attrs.get("grid_centre", 0.0))[0])
    k = int(np.nanargmin(np.abs(x0 - centre_x)))
    out["thickness"] = float(sl["thickness"][k])
    # half a bin below the free surface along the slice: the top bin of the layer
    p0 = np.array([float(sl["x0"][k]), float(sl["z0"][k])])
    tangent = np.array([float(sl["tangent_x"][k]), float(sl["tangent_z"][k])])
    inward = np.array([tangent[1], -tangent[0]])
    if inward[1] > 0:  # the slice runs into the bed, i.e. downwards
        inward = -inward
    p = p0 + 0.5 * float(pooled.attrs["bin_size_m"]) * inward
    v = pooled["velocity"].isel(time=0) if "time" in pooled["velocity"].dims else pooled["velocity"]
    vb = v.sel(x=p[0], z=p[1], method="nearest")
    vt = float(vb.sel(i="x")) * tangent[0] + float(vb.sel(i="z")) * tangent[1]
    out["surface_velocity"] = vt
    return out


def _fit(windows, family: str) -> dict[str, float]:
    from granflow import laws

    if family == "friction":
        fit = laws.fit_friction(windows, law="jop")
    else:
        fit = laws.fit_packing(windows, law="linear")
    out = {}
    for p in fit["param"].values:
        p = str(p)
        if p in OUTCOMES:
            out[p] = float(fit["value"].sel(param=p))
            out[p + "_low"] = float(fit["ci_low"].sel(param=p))
            out[p + "_high"] = float(fit["ci_high"].sel(param=p))
    return out


def _contacts(path, first_frame: int) -> dict[str, float]:
    from granflow.h5md import H5MDSource

    with H5MDSource(path) as src:
        d = float(src.parameters["bead_diameter"])
        n_beads = int(src.parameters["n_beads"])
        n_frames = len(src.step)
        coord, total, count, largest = [], 0.0, 0, 0.0
        for f in range(first_frame, n_frames):
            c = src.read_contacts(f)
            coord.append(2.0 * len(c.pairs) / n_beads)
            if len(c.pairs):
                ov = (d - np.linalg.norm(c.branch, axis=1)) / d
                total += float(ov.sum())
                count += ov.size
                largest = max(largest, float(ov.max()))
    if not coord:
        raise ValueError(f"no frames at or after frame {first_frame} (the file has {n_frames})")
    if count == 0:
        raise ValueError("no bead-bead contacts in the production frames")
    return {
        "coordination": float(np.mean(coord)),
        "overlap_mean": total / count,
        "overlap_max": largest,
    }


def _settling(path) -> dict[str, float]:
    from granflow import features

    return {"settling_time": float(features.steady_state(features.settling(path))["first_time"])}


def analyse_run(
    path: str | os.PathLike, settle: float, *, bin_size: float = 2.5, window: int = 10
) -> tuple[dict[str, float], dict[str, str]]:
    """Measure the outcomes of one run file (see the module docstring).

    Parameters
    ----------
    path : path
        A run file of :func:`granflow.simulate`.
    settle : float
        Time (s) from which frames count as production (steady flow).
    bin_size : float
        Bin edge in bead diameters of the fields.
    window : int
        Frames pooled into one window for the μ(I) and φ(I) fits.

    Returns
    -------
    values : dict
        Outcome name -> value (NaN when not measured), intervals as ``<name>_low`` and
        ``<name>_high``; ``cpu_per_second`` is not measured here.
    reasons : dict
        Outcome name -> why it is NaN (only the failed ones).
    """
    import granflow as gf
    from granflow import fields

    values: dict[str, float] = {}
    reasons: dict[str, str] = {}

    def attempt(group, compute):
        try:
            values.update(compute())
        except Exception as exc:  # noqa: BLE001 - a failed outcome is NaN with its reason
            why = f"{type(exc).__name__}: {exc}"
            for name in _GROUPS[group]:
                reasons[name] = why

    first = 0
    ds = None
    try:
        with gf.h5md.H5MDSource(path) as src:
            times = np.asarray(src.time, float)
        first = int(np.searchsorted(times, settle - 1e-9))
        if first >= len(times):
            raise ValueError(
                f"no frame at or after settle = {settle} s (last frame at {times[-1]:.4g} s)"
            )
        ds = gf.open(path, bin_size=bin_size, frames=slice(first, None))
    except Exception as exc:  # noqa: BLE001
        why = f"{type(exc).__name__}: {exc}"
        for g in ("surfaces", "friction", "packing"):
            for name in _GROUPS[g]:
                reasons[name] = why
    if ds is not None:
        n = ds.sizes["time"]
        pooled = fields.pool(ds, time=n).load()
        attempt("surfaces", lambda: _surfaces(pooled))
        windows = fields.pool(ds, time=min(window, n)).load() if n >= 2 * window else pooled
        attempt("friction", lambda: _fit(windows, "friction"))
        attempt("packing", lambda: _fit(windows, "packing"))
    attempt("contacts", lambda: _contacts(path, first))
    attempt("settling", lambda: _settling(path))
    for name in OUTCOMES:
        if name != "cpu_per_second":
            values.setdefault(name, math.nan)
            if name in INTERVALS:
                values.setdefault(name + "_low", math.nan)
                values.setdefault(name + "_high", math.nan)
    return values, reasons
