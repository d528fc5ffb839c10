"""The accuracy study as a text table (reStructuredText grid)."""

from __future__ import annotations

import numpy as np
import xarray as xr

from ._error import error_in_noise, speedup

__all__ = ["format_table"]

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
