"""The accuracy and physics studies as text tables (reStructuredText grids)."""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from ._error import error_in_noise, speedup

__all__ = ["format_table", "format_physics_table"]

# (outcome, header, scale, format)
_COLUMNS = [
    ("repose_ellipse", "repose ellipse (°)", 1.0, "{:.2f}"),
    ("repose_linear", "repose linear (°)", 1.0, "{:.2f}"),
    ("thickness", "h (mm)", 1e3, "{:.1f}"),
    ("surface_velocity", "v_s (m/s)", 1.0, "{:.3f}"),
    ("mu1", "μ1", 1.0, "{:.3f}"),
    ("phi_max", "φ_max", 1.0, "{:.3f}"),
    ("coordination", "Z", 1.0, "{:.2f}"),
    ("overlap_max", "max δ/d (%)", 100.0, "{:.2f}"),
    ("settling_time", "settled (s)", 1.0, "{:.2f}"),
]


def _cell(mean, z, free, fmt, scale):
    if not np.isfinite(mean):
        return "n/a"
    text = fmt.format(mean * scale)
    if np.isfinite(z):
        text += f" ({z:+.1f}{'' if free else '*'})"
    return text


def format_table(ds: xr.Dataset, diameter_ratio: float | None = None) -> str:
    """The mean of each outcome per cell, its error in noise units, and the cost.

    Each entry is ``mean (error / noise)``; a ``*`` marks an error outside the seed
    noise (not free). The last rows give the noise σ of each outcome.

    Parameters
    ----------
    ds : xarray.Dataset
        Results of :func:`granflow.study.accuracy`.
    diameter_ratio : float, optional
        Default: every D/d in ``ds``, one table each.

    Returns
    -------
    str
    """
    ratios = ds["diameter_ratio"].values if diameter_ratio is None else [diameter_ratio]
    names = [c[0] for c in _COLUMNS]
    err = error_in_noise(ds, names)
    up = speedup(ds)
    cost = ds["cpu_per_second"].mean("seed")
    blocks = []
    for r in ratios:
        header = ["tc (s)", "dt"] + [c[1] for c in _COLUMNS] + ["CPU s/s", "speed-up"]
        rows = []
        for t in ds["tc"].values:
            for q in ds["dt_ratio"].values:
                row = [f"{t:.0e}", f"tc/{q:g}"]
                for name, _, scale, fmt in _COLUMNS:
                    e = err.sel(outcome=name, tc=t, dt_ratio=q, diameter_ratio=r)
                    row.append(
                        _cell(
                            float(e["mean"]), float(e["error_noise"]), bool(e["free"]), fmt, scale
                        )
                    )
                c = float(cost.sel(tc=t, dt_ratio=q, diameter_ratio=r))
                s = float(up.sel(tc=t, dt_ratio=q, diameter_ratio=r))
                row += [
                    f"{c:.0f}" if np.isfinite(c) else "n/a",
                    f"{s:.1f}×" if np.isfinite(s) else "n/a",
                ]
                rows.append(row)
        noise = ["noise σ", ""]
        for name, _, scale, fmt in _COLUMNS:
            sg = float(err["noise"].sel(outcome=name, diameter_ratio=r))
            noise.append(fmt.format(sg * scale) if np.isfinite(sg) else "n/a")
        rows.append(noise + ["", ""])
        widths = [max(len(x[k]) for x in [header] + rows) for k in range(len(header))]
        line = "+" + "+".join("-" * (w + 2) for w in widths) + "+"
        head = "+" + "+".join("=" * (w + 2) for w in widths) + "+"

        def fmt_row(cells, widths=widths):
            return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths)) + " |"

        text = [f"D/d = {r:g}", "", line, fmt_row(header), head]
        for row in rows:
            text += [fmt_row(row), line]
        blocks.append("\n".join(text))
    return "\n\n".join(blocks)


# the physics study: the atlas's columns and the bed's rotation
_PHYSICS_COLUMNS = _COLUMNS + [
    ("bed_rotation", "L/L_solid", 1.0, "{:.2f}"),
    ("mean_spin", "|ω| (rad/s)", 1.0, "{:.1f}"),
]


def format_physics_table(ds: xr.Dataset) -> str:
    """The physics study as a table: each model's means, changes in noise units, cost.

    Each entry is ``mean (change / σ)`` with σ the seed noise pooled from the model and
    the reference (:func:`granflow.study.physics_error`); ``*`` marks a change outside
    the noise. The cost column gives the mean CPU seconds per simulated second and the
    range over the seeds; the speed-up is the reference's mean cost over the model's.
    The last row is the reference's own seed standard deviation.

    Parameters
    ----------
    ds : xarray.Dataset
        Results of :func:`granflow.study.physics`.

    Returns
    -------
    str
    """
    from ._physics import physics_error

    names = [c[0] for c in _PHYSICS_COLUMNS if c[0] in ds]
    cols = [c for c in _PHYSICS_COLUMNS if c[0] in names]
    err = physics_error(ds, names)
    header = ["model"] + [c[1] for c in cols] + ["CPU s/s (range)", "speed-up"]
    rows = []
    for m in ds["model"].values:
        row = [str(m)]
        for name, _, scale, fmt in cols:
            e = err.sel(outcome=name, model=m)
            z = float(e["error_noise"]) if m != "reference" else math.nan
            row.append(_cell(float(e["mean"]), z, bool(e["free"]), fmt, scale))
        c, lo, hi = (float(err[k].sel(model=m)) for k in ("cost", "cost_low", "cost_high"))
        s = float(err["speedup"].sel(model=m))
        row += [
            f"{c:.1f} ({lo:.1f}–{hi:.1f})" if np.isfinite(c) else "n/a",
            f"{s:.2f}×" if np.isfinite(s) else "n/a",
        ]
        rows.append(row)
    noise = ["σ (reference)"]
    for name, _, scale, fmt in cols:
        sg = float(err["spread"].sel(outcome=name, model="reference"))
        noise.append(fmt.format(sg * scale) if np.isfinite(sg) else "n/a")
    rows.append(noise + ["", ""])
    widths = [max(len(x[k]) for x in [header] + rows) for k in range(len(header))]
    line = "+" + "+".join("-" * (w + 2) for w in widths) + "+"
    head = "+" + "+".join("=" * (w + 2) for w in widths) + "+"

    def fmt_row(cells):
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths)) + " |"

    title = (
        f"D/d = {float(ds['diameter_ratio']):g}, tc = {float(ds['tc']):g} s, "
        f"dt = tc/{float(ds['dt_ratio']):g}, {ds.sizes['seed']} seeds"
    )
    text = [title, "", line, fmt_row(header), head]
    for row in rows:
        text += [fmt_row(row), line]
    return "\n".join(text)
