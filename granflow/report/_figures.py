"""``granflow report``: the reference study's figure set for one run or a sweep, as HTML.

:func:`report` opens a run (or the runs of a sweep), pools its snapshots into windows,
derives the fields, runs the analyses of granflow's laws and features and writes one PNG per
figure and an ``index.html`` that shows them with captions. The figures are those of the
thesis (chapters 5–7): maps of |v|, |σk|, |σc|, |τ|, p, φ, |L|, |S_L|/|L|, I, div v,
|D_vol|/|D_dev| and θ with the drum outline; the equilibrium and free surfaces over |v|;
the slices of the flowing layer; μ(I) and φ(I) with their fitted laws; θ histograms; the
thickness–flux power law and the ellipse of the dynamic angle of repose; and the head,
shoulder and centre-of-mass series. A sweep (an ``rpm`` dimension) gets the 3 × 3 panel
layout of the reference, one panel per speed on a shared colour scale.

A figure whose analysis fails on the data — a fit with too few bins, a bed too thin for a
surface — becomes a captioned note in ``index.html`` that says why, never a crash.
"""

from __future__ import annotations

import argparse
import contextlib
import html
import json
import os
import pathlib
import sys
import time as _time
import traceback
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
import xarray as xr

__all__ = ["Figure", "Report", "report", "add_parser"]


@dataclass
class Figure:
    """One entry of a report: a PNG that was written, or a note saying why not."""

    name: str
    caption: str
    path: pathlib.Path | None = None
    note: str | None = None
    details: str | None = None
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return self.path is not None


@dataclass
class Report:
    """What :func:`report` wrote: the ``index.html`` path and every figure entry."""

    index: pathlib.Path
    figures: list[Figure] = field(default_factory=list)

    @property
    def written(self) -> list[Figure]:
        return [f for f in self.figures if f.ok]

    @property
    def notes(self) -> list[Figure]:
        return [f for f in self.figures if not f.ok]


class _AnalysisError(RuntimeError):
    """An analysis a figure needs failed earlier; the message says why."""


# ---------------------------------------------------------------------------------------
# the data a report works on


class _Context:
    """The opened data, with each shared analysis computed once (or its failure kept)."""

    def __init__(self, ds: xr.Dataset, observables: list[tuple[Any, xr.Dataset]], window: int):
        self.raw = ds
        self.observables = observables
        self.window = window
        self.sweep = "rpm" in ds.dims
        self._cache: dict[str, Any] = {}

    def cached(self, key: str, compute: Callable[[], Any]) -> Any:
        if key not in self._cache:
            try:
                self._cache[key] = (True, compute())
            except Exception as exc:  # noqa: BLE001 - kept, reported by each figure
                self._cache[key] = (False, f"{type(exc).__name__}: {exc}")
        ok, value = self._cache[key]
        if not ok:
            raise _AnalysisError(value)
        return value

    @property
    def pooled(self) -> xr.Dataset:
        """Windows of ``window`` snapshots pooled exactly (moments summed, fields re-derived)."""
        return self.cached("pooled", self._pool)

    def _pool(self) -> xr.Dataset:
        ds = self.raw
        has_moments = any(str(v).startswith("moment_") for v in ds.data_vars)
        n = ds.sizes.get("time", 1)
        if not has_moments or n < 2 or self.window <= 1:
            return ds.load()
        from granflow import fields

        # pooled windows are small (windows x bins): load once, every figure reuses them
        return fields.pool(ds, time=min(self.window, n)).load()

    def runs(self) -> list[tuple[Any, xr.Dataset]]:
        """(rpm or None, pooled Dataset of that run) for each run."""
        p = self.pooled
        if not self.sweep:
            return [(p.attrs.get("drum_rpm"), p)]
        return [(float(r), p.sel(rpm=r)) for r in p["rpm"].values]


def _series(path) -> xr.Dataset:
    """Head, shoulder and centre-of-mass series of a run (granflow.features.settling)."""
    from granflow import features

    series = features.settling(path)
    try:
        from granflow.h5md import read_parameters

        series.attrs.setdefault("drum_rpm", float(read_parameters(path)["drum_rpm"]))
    except Exception:  # noqa: BLE001 - the speed only labels the panel
        pass
    return series


def _steady_frame(series: xr.Dataset) -> tuple[int, str]:
    """First steady frame by features.steady_state, and a line saying how it was chosen."""
    from granflow import features

    try:
        st = features.steady_state(series)
    except Exception as exc:  # noqa: BLE001 - analyse every frame, and say why
        return 0, f"all frames (no steady state detected: {exc})"
    first = int(st["first_frame"])
    return first, f"from frame {first} (t = {float(st['first_time']):.4g} s, steady_state)"


def _paths(source) -> list[pathlib.Path] | None:
    """The run files of a path, folder or sequence source (None for a Dataset)."""
    if isinstance(source, xr.Dataset):
        return None
    if isinstance(source, (str, os.PathLike)):
        p = pathlib.Path(source)
        if p.is_dir():
            from granflow.readers import sweep_paths

            return sweep_paths(p)
        if not p.is_file():
            raise FileNotFoundError(
                f"{p}: no such run file; expected an H5MD file written by granflow.simulate "
                "(granflow simulate ... -o run.h5) or a sweep folder"
            )
        return [p]
    return [pathlib.Path(q) for q in source]


def _open(source, *, bin_size: float, first_frame, chunks=None):
    """(Dataset, [(rpm, series)], how the frames were chosen) for any report source."""
    paths = _paths(source)
    if paths is None:
        ds = source
        first = 0 if first_frame in (None, "auto") else int(first_frame)
        if first:
            ds = ds.isel(time=slice(first, None))
        return ds, [], ("all frames" if not first else f"from frame {first}")
    obs = []
    for p in paths:
        try:
            series = _series(p)
            obs.append((series.attrs.get("drum_rpm"), series))
        except Exception:  # noqa: BLE001 - the settling figure says it is missing
            obs.append((None, None))
    if first_frame == "auto":
        chosen = [_steady_frame(o) for _, o in obs if o is not None]
        first = max((c[0] for c in chosen), default=0)
        how = "; ".join(c[1] for c in chosen) if len(chosen) == 1 else (
            f"from frame {first} (latest steady frame over the runs)")
    else:
        first = int(first_frame or 0)
        how = f"from frame {first}" if first else "all frames"
    obs = [(r, o) for r, o in obs if o is not None]
    frames = slice(first, None) if first else None
    if len(paths) == 1:
        import granflow

        ds = granflow.open(paths[0], bin_size=bin_size, frames=frames, chunks=chunks)
    else:
        from granflow.sweep import open_sweep

        ds = open_sweep(paths, bin_size=bin_size, first_frame=first or None, chunks=chunks)
    return ds, obs, how


# ---------------------------------------------------------------------------------------
# figures


def _plt():
    import matplotlib.pyplot as plt

    return plt


_MAPS = [
    ("map_speed", "speed", "Speed |v| of the bins, mean over the pooled windows (thesis Fig. 5.2)."),
    ("map_stress_kinetic", "stress_kinetic_norm",
     "Magnitude of the kinetic stress |σk| (log scale; Fig. 5.3): large only in the "
     "collisional flowing layer."),
    ("map_stress_contact", "stress_contact_norm",
     "Magnitude of the contact stress |σc| (Fig. 5.4): it grows with depth."),
    ("map_shear_stress", "shear_stress_norm", "Magnitude of the shear stress |τ| = |σ + pI| (Fig. 5.5)."),
    ("map_pressure", "pressure", "Pressure p = −tr σ / 3 (tension-positive stress)."),
    ("map_packing_fraction", "packing_fraction",
     "Packing fraction φ from the exact sphere ∩ bin volumes."),
    ("map_velocity_gradient", "velocity_gradient_norm",
     "Magnitude of the velocity gradient |L| from the regression in each bin."),
    ("map_velocity_gradient_error", "velocity_gradient_relative_error",
     "Relative standard error of the regression |S_L| / |L| (log scale)."),
    ("map_inertial_number", "inertial_number",
     "Inertial number I = √2 |D| d √(ρp / p) (log scale); quasi-static below 1e-2, "
     "collisional above 0.2."),
    ("map_divergence", "divergence",
     "Divergence of the velocity div v = tr D (Fig. 6.1): the incompressibility test."),
    ("map_compressibility", "compressibility",
     "Volumetric over deviatoric strain rate |D_vol| / |D_dev| (log scale): ≪ 1 where "
     "the flow is incompressible."),
    ("map_coaxiality", "coaxiality",
     "Coaxiality θ (degrees) between the principal directions of τ and D in the (x, z) "
     "plane (Fig. 6.4); blank where either has repeated eigenvalues."),
]


def _map_figure(quantity_name: str):
    def draw(ctx: _Context):
        from granflow import plot

        ds = ctx.pooled
        da = plot.occupied(ds, plot.quantity(ds, quantity_name))  # empty bins blank
        radius = ds.attrs.get("drum_radius")
        if ctx.sweep:
            return plot.panels(da, "rpm", drum_radius=radius)
        ax = plot.map(da, drum_radius=radius)
        rpm = ds.attrs.get("drum_rpm")
        if rpm is not None:
            ax.set_title(f"{float(rpm):g} rpm")
        return ax.figure

    return draw


def _features(ctx: _Context, rpm, ds):
    """Free and equilibrium surfaces and the centre of circulation of one run (cached)."""
    from granflow import features

    def compute():
        free = features.free_surface(ds)
        eq = features.equilibrium_surface(ds, free=free)
        try:
            centre = features.centre_of_circulation(ds, equilibrium=eq)
        except Exception:  # noqa: BLE001 - the surfaces are drawn without it
            centre = None
        return free, eq, centre

    return ctx.cached(f"features:{rpm}", compute)


def _slices(ctx: _Context, rpm, ds):
    from granflow import features

    def compute():
        free, eq, _ = _features(ctx, rpm, ds)
        return features.slices(ds, s=10, n=20, normal_to="free", free=free, equilibrium=eq)

    return ctx.cached(f"slices:{rpm}", compute)


def _axes_grid(n: int):
    plt = _plt()
    if n == 1:
        fig, ax = plt.subplots(figsize=(6.4, 5.6), layout="constrained")
        return fig, [ax]
    ncols = min(3, n)
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.8 * nrows), squeeze=False,
                             layout="constrained")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    return fig, list(axes.flat)[:n]


def _title(ax, rpm, extra: str = ""):
    parts = [f"{float(rpm):g} rpm"] if rpm is not None else []
    if extra:
        parts.append(extra)
    if parts:
        ax.set_title(", ".join(parts), fontsize="medium")


def _draw_surfaces(ctx: _Context):
    from granflow import plot

    runs = ctx.runs()
    fig, axes = _axes_grid(len(runs))
    for k, (ax, (rpm, ds)) in enumerate(zip(axes, runs)):
        free, eq, centre = _features(ctx, rpm, ds)
        feats = [eq, free] + ([centre] if centre is not None else [])
        plot.plot_features(ds, *feats, ax=ax, legend=(k == 0))
        _title(ax, rpm)
    return fig


def _draw_slices(ctx: _Context):
    from granflow import plot

    runs = ctx.runs()
    fig, axes = _axes_grid(len(runs))
    for k, (ax, (rpm, ds)) in enumerate(zip(axes, runs)):
        free, eq, _ = _features(ctx, rpm, ds)
        plot.plot_features(ds, free, eq, _slices(ctx, rpm, ds), ax=ax, legend=(k == 0))
        _title(ax, rpm)
    return fig


def _draw_law(ctx: _Context, family: str):
    """μ(I) or φ(I) of every bin and window with every law that could be fitted."""
    from granflow import laws, plot

    plt = _plt()
    fitter = laws.fit_friction if family == "friction" else laws.fit_packing
    fits, failures = {}, []
    for law in laws.law_names(family):
        try:
            fits[law] = fitter(ctx.pooled, law=law)
        except Exception as exc:  # noqa: BLE001 - one failed law is named in the title
            failures.append(f"{law} ({exc})")
    if not fits:
        raise ValueError(f"no {family} law could be fitted: " + "; ".join(failures))
    fig, ax = plt.subplots(figsize=(7.0, 4.8), layout="constrained")
    draw = plot.plot_friction if family == "friction" else plot.plot_packing
    draw(ctx.pooled, fits=fits, ax=ax)
    if failures:
        ax.set_title("not fitted: " + ", ".join(f.split(" (")[0] for f in failures),
                     fontsize="small")
    lines = []
    for law, fit in fits.items():
        pars = ", ".join(
            f"{p} = {float(v):.4g} ± {float(e):.2g}"
            for p, v, e in zip(fit["param"].values, fit["value"].values, fit["stderr"].values))
        lines.append(f"{law:<12s} {pars}   RMSE {float(fit['rmse']):.4g}, n = {int(fit['n'])}")
    lines += [f"{f.split(' (')[0]:<12s} not fitted: {f.split(' (', 1)[1][:-1]}" for f in failures]
    return fig, "\n".join(lines)


def _draw_coaxiality_histogram(ctx: _Context):
    from granflow import plot

    plt = _plt()
    if ctx.sweep:
        fig, ax = plt.subplots(figsize=(7.0, 4.6), layout="constrained")
        plot.plot_coaxiality_histograms(ctx.pooled, ax=ax, dim="rpm")
        return fig
    H = plot.coaxiality_histograms({"run": ctx.pooled})
    frac = np.asarray(H.values[0], float)
    if not np.isfinite(frac).any():
        raise ValueError("no bin has a defined coaxiality (all NaN)")
    edges = np.asarray(H.attrs["theta_edges"], float)
    fig, ax = plt.subplots(figsize=(6.4, 4.2), layout="constrained")
    ax.stairs(frac, edges, fill=True, alpha=0.4)
    ax.stairs(frac, edges, lw=1.5)
    ax.set_xscale("log")
    ax.set_xlabel("coaxiality θ (degree)")
    ax.set_ylabel("fraction of bins × windows")
    _title(ax, ctx.raw.attrs.get("drum_rpm"))
    return fig


def _draw_scaling(ctx: _Context):
    from granflow import features, plot

    plt = _plt()
    runs = ctx.runs()
    sls, fits = [], []
    for rpm, ds in runs:
        sl = _slices(ctx, rpm, ds)
        sls.append(sl)
        fits.append(features.fit_scaling(sl))
    if not ctx.sweep:
        fig, ax = plt.subplots(figsize=(6.4, 4.6), layout="constrained")
        plot.plot_scaling(sls[0], fits[0], ax=ax)
        ax.set_xscale("log")
        ax.set_yscale("log")
        m = fits[0]["value"].sel(param="m")
        lo, hi = (float(fits[0][k].sel(param="m")) for k in ("ci_low", "ci_high"))
        _title(ax, runs[0][0], f"m = {float(m):.2f} (95 % CI {lo:.2f} – {hi:.2f})")
        return fig, _scaling_lines(runs, fits)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.6), layout="constrained")
    plot.plot_scaling(sls, features.fit_scaling(sls), ax=ax)
    ax.set_xscale("log")
    ax.set_yscale("log")
    rpm = [r for r, _ in runs]
    m = np.array([float(f["value"].sel(param="m")) for f in fits])
    lo = np.array([float(f["ci_low"].sel(param="m")) for f in fits])
    hi = np.array([float(f["ci_high"].sel(param="m")) for f in fits])
    ax2.errorbar(rpm, m, yerr=[m - lo, hi - m], fmt="o-", capsize=3)
    ax2.set_xlabel("drum speed (rpm)")
    ax2.set_ylabel("exponent m of √Q* = a (h/d)^m")
    return fig, _scaling_lines(runs, fits)


def _scaling_lines(runs, fits) -> str:
    lines = []
    for (rpm, _), fit in zip(runs, fits):
        v = {str(p): float(x) for p, x in zip(fit["param"].values, fit["value"].values)}
        lo, hi = (float(fit[k].sel(param="m")) for k in ("ci_low", "ci_high"))
        head = f"{rpm:g} rpm: " if rpm is not None else ""
        lines.append(f"{head}m = {v['m']:.3f} (95 % CI {lo:.3f} – {hi:.3f}), a = {v['a']:.3g}, "
                     f"<v_t> ~ h^{2 * v['m'] - 1:.2f}, n = {int(fit['n'])} slices")
    return "\n".join(lines)


def _draw_ellipse(ctx: _Context):
    from granflow import features, plot

    runs = ctx.runs()
    fig, axes = _axes_grid(len(runs))
    lines = []
    for k, (ax, (rpm, ds)) in enumerate(zip(axes, runs)):
        _, eq, _ = _features(ctx, rpm, ds)
        rep = features.dynamic_repose(eq)
        plot.plot_features(ds, eq, rep, ax=ax, legend=(k == 0))
        angle = abs(float(rep["angle"]))
        _title(ax, rpm, f"repose {angle:.1f}°")
        head = f"{rpm:g} rpm: " if rpm is not None else ""
        lines.append(f"{head}dynamic angle of repose {angle:.2f}°, semi-axes "
                     f"{float(rep['semi_major']) * 1e3:.1f} mm × {float(rep['semi_minor']) * 1e3:.1f} mm")
    return fig, "\n".join(lines)


def _draw_series(ctx: _Context):
    from granflow import features, plot

    if not ctx.observables:
        raise KeyError("no /observables series in the run file(s) (head, shoulder, "
                       "centre_of_mass)")
    fig, axes = _axes_grid(len(ctx.observables))
    lines = []
    for ax, (rpm, obs) in zip(axes, ctx.observables):
        head = f"{float(rpm):g} rpm: " if rpm is not None else ""
        try:
            steady = features.steady_state(obs)
            lines.append(f"{head}steady from frame {int(steady['first_frame'])} "
                         f"(t = {float(steady['first_time']):.4g} s)")
        except Exception as exc:  # noqa: BLE001 - a run still settling: no marker
            steady = None
            lines.append(f"{head}no steady state detected: {exc}")
        plot.plot_settling(obs, steady, ax=ax)
        _title(ax, rpm)
    if len(axes) == 1:
        fig.set_size_inches(6.4, 4.2)
    return fig, "\n".join(lines)


def _figure_specs() -> list[tuple[str, str, Callable[[_Context], Any]]]:
    specs = [(name, caption, _map_figure(q)) for name, q, caption in _MAPS]
    specs += [
        ("surfaces", "Equilibrium surface (white: minimum |v| along lines through the bed, "
         "thesis Algorithm 2) and free surface (red dashed: upper boundary of the occupied "
         "bins) over |v| (Fig. 7.1).", _draw_surfaces),
        ("slices", "The 20 slices through the middle 80 % of the flowing layer (s = 10), "
         "normal to the free surface, over |v|.", _draw_slices),
        ("friction_law", "Effective friction μ = |τ|_J / p (Jop's norm) against the inertial "
         "number for every bin and window, coloured by θ, with the fitted linear (da Cruz), "
         "sigmoid (Jop) and log-linear laws.", lambda c: _draw_law(c, "friction")),
        ("packing_law", "Packing fraction φ against the inertial number, with the fitted "
         "linear, power (Hatano) and exponential (Pathmathas) laws.",
         lambda c: _draw_law(c, "packing")),
        ("coaxiality_histogram", "Histogram of the coaxiality θ on logarithmic bins "
         "(Fig. 6.8).", _draw_coaxiality_histogram),
        ("scaling", "Thickness–flux scaling √Q* = a (h/d)^m along the slices, with the 95 % "
         "interval of m (Table 7.1).", _draw_scaling),
        ("ellipse", "Ellipse fitted to the equilibrium surface (Halir & Flusser); the angle "
         "of its semi-major axis is the global dynamic angle of repose.", _draw_ellipse),
        ("settling", "Head H_h (max z of the beads), departure shoulder H_d (max z of the beads "
         "touching the drum) and centre of mass H_c against time (thesis §3.4.3).",
         _draw_series),
    ]
    return specs


FIGURES: tuple[str, ...] = tuple(name for name, _, _ in _figure_specs())
"""Names (PNG stems) of the figures a report writes, in order."""


# ---------------------------------------------------------------------------------------
# html

_CSS = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 80em; color: #222; }
h1 { font-size: 1.5em; } table { border-collapse: collapse; margin-bottom: 1em; }
td, th { padding: 0.15em 0.8em; border-bottom: 1px solid #ddd; text-align: left; }
.grid { display: flex; flex-wrap: wrap; gap: 1.2em; }
figure { margin: 0; flex: 1 1 28em; max-width: 40em; }
figure img { width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: 0.9em; margin-top: 0.3em; }
.note { background: #fff6e0; border: 1px solid #e8c872; padding: 0.8em; }
.note code { white-space: pre-wrap; font-size: 0.85em; }
pre.details { font-size: 0.8em; background: #f6f6f6; padding: 0.5em; white-space: pre-wrap; }
"""


def _html(title: str, info: dict[str, str], figures: list[Figure], out_dir: pathlib.Path) -> str:
    rows = "\n".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>"
                     for k, v in info.items())
    items = []
    for f in figures:
        cap = html.escape(f.caption)
        if f.ok:
            src = html.escape(f.path.relative_to(out_dir).as_posix())
            details = (f'<pre class="details">{html.escape(f.details)}</pre>'
                       if f.details else "")
            items.append(f'<figure id="{f.name}"><img src="{src}" alt="{html.escape(f.name)}">'
                         f"<figcaption><b>{html.escape(f.name)}</b>. {cap}</figcaption>"
                         f"{details}</figure>")
        else:
            items.append(f'<figure id="{f.name}" class="note"><figcaption><b>{html.escape(f.name)}'
                         f"</b>. {cap}</figcaption><p>Not drawn for this data: "
                         f"<code>{html.escape(f.note or '')}</code></p></figure>")
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>\n"
        f"<h1>{html.escape(title)}</h1>\n<table>{rows}</table>\n"
        f"<div class=\"grid\">\n" + "\n".join(items) + "\n</div>\n</body></html>\n"
    )


def _info(ds: xr.Dataset, window: int, frames_how: str) -> dict[str, str]:
    info = {}
    a = ds.attrs
    if "rpm" in ds.dims:
        info["speeds"] = ", ".join(f"{float(r):g}" for r in ds["rpm"].values) + " rpm"
    elif "drum_rpm" in a:
        info["drum speed"] = f"{float(a['drum_rpm']):g} rpm"
    if "drum_radius" in a:
        info["drum diameter"] = f"{2 * float(a['drum_radius']) * 1e3:g} mm"
    if "bead_diameter" in a:
        info["bead diameter"] = f"{float(a['bead_diameter']) * 1e3:g} mm"
    if "period" in a:
        info["axial period"] = f"{float(a['period']) * 1e3:g} mm"
    if "time" in ds.dims:
        t = ds["time"].values
        info["snapshots"] = f"{ds.sizes['time']} ({float(np.min(t)):.4g} s – {float(np.max(t)):.4g} s)"
    info["frames analysed"] = frames_how
    if any(str(v).startswith("moment_") for v in ds.data_vars):
        info["pooling"] = f"windows of {window} snapshots (moments summed exactly)"
    else:
        info["pooling"] = "none: the Dataset has no moment_* variables, fields as given"
    if "x" in ds.dims and len(ds["x"]) > 1:
        info["bin size"] = f"{float(ds['x'][1] - ds['x'][0]) * 1e3:.3g} mm"
    if a.get("notes"):
        info["notes"] = str(a["notes"])
    import granflow

    info["granflow"] = granflow.__version__
    return info


# ---------------------------------------------------------------------------------------
# public entry points


def report(
    source: str | os.PathLike | Sequence[str | os.PathLike] | xr.Dataset,
    out_dir: str | os.PathLike | None = None,
    *,
    bin_size: float = 2.5,
    window: int = 10,
    first_frame: int | str | None = "auto",
    observables: xr.Dataset | None = None,
    title: str | None = None,
    dpi: int = 100,
    only: Sequence[str] | None = None,
    progress: bool = False,
) -> Report:
    """Write the reference's figure set of a run or a sweep as PNGs and an ``index.html``.

    Parameters
    ----------
    source : path, sequence of paths, folder or xarray.Dataset
        A run file written by :func:`granflow.simulate`; several run files or a folder of
        them (a sweep, opened with :func:`granflow.open_sweep`, figures in panels per
        speed); or a Dataset of the contract (with an ``rpm`` dim for a sweep).
    out_dir : path, optional
        Folder for the PNGs and ``index.html``; default ``<run>_report`` beside the run file
        (``report`` in the working directory for a Dataset).
    bin_size : float
        Bin edge in bead diameters (the reference: 2.5).
    window : int
        Snapshots pooled exactly into each window before fields are derived (the
        reference: 10). The maps show the mean over windows; the scatter plots every bin
        of every window.
    first_frame : int, "auto" or None
        First snapshot to analyse. ``"auto"`` (default): the first steady frame that
        :func:`granflow.features.steady_state` proposes from the run's head, shoulder and
        centre-of-mass series (all frames, with a line on the page saying why, when it
        finds none); None or 0: every frame.
    observables : xarray.Dataset, optional
        Settling series for a Dataset ``source`` (see :func:`granflow.plot.read_observables`).
    title : str, optional
        Page title.
    dpi : int
        Resolution of the PNGs.
    only : sequence of str, optional
        Draw only these figures (names of :data:`FIGURES`).
    progress : bool
        Print one line per figure.

    Returns
    -------
    Report
        ``index`` (the path of ``index.html``) and one :class:`Figure` per figure: its PNG
        path, or the note that replaced it. ``report.json`` beside the page holds the
        same entries (and the fitted numbers) as data.

    Examples
    --------
    >>> rep = report("run.h5", "run_report")  # doctest: +SKIP
    >>> rep.index                             # doctest: +SKIP
    PosixPath('run_report/index.html')
    """
    plt = _plt()
    if window < 1:
        raise ValueError(f"window must be a positive number of snapshots, got {window}")
    unknown = sorted(set(only or ()) - set(FIGURES))
    if unknown:
        raise ValueError(f"unknown figure name(s) {unknown}; expected some of {list(FIGURES)}")
    if out_dir is None:
        if isinstance(source, (str, os.PathLike)) and pathlib.Path(source).is_file():
            p = pathlib.Path(source)
            out_dir = p.with_name(p.stem + "_report")
        elif isinstance(source, (str, os.PathLike)):
            out_dir = pathlib.Path(source) / "report"
        else:
            out_dir = pathlib.Path("report")
    out_dir = pathlib.Path(out_dir)
    # the source is opened (and refused) before the folder exists: no empty folder left
    ds, obs, frames_how = _open(source, bin_size=bin_size, first_frame=first_frame)
    if observables is not None:
        obs = [(observables.attrs.get("drum_rpm"), observables)]
    if ds.sizes.get("time", 0) == 0:
        from granflow.errors import MissingDataError

        raise MissingDataError(
            f"{source}: no frame to report on ({frames_how}); the run has written no "
            "snapshot yet, or first_frame is past the last one. Fix: let the run write "
            "frames, or pass first_frame=0"
        )
    created = _make_folder(out_dir)
    try:
        return _write(out_dir, ds, obs, frames_how, source, window, title, only, plt, dpi,
                      progress)
    except OSError as exc:  # a read-only or full folder: leave nothing half-written
        _remove_written(out_dir, created)
        raise _ReportWriteError(
            f"{out_dir}: cannot write the report ({exc.strerror or exc}); nothing was left "
            "there. Fix: choose another folder with -o, or free space"
        ) from None


class _ReportWriteError(OSError):
    """The report folder refused a write (one line on the command line)."""


def _make_folder(out_dir: pathlib.Path) -> bool:
    """Create ``out_dir``; whether it was new (so a failed report removes it)."""
    created = not out_dir.exists()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _ReportWriteError(
            f"{out_dir}: cannot create the report folder ({exc.strerror or exc}). Fix: "
            "choose another folder with -o"
        ) from None
    return created


def _remove_written(out_dir: pathlib.Path, created: bool) -> None:
    names = [f"{name}.png" for name in FIGURES] + ["index.html", "report.json"]
    for name in names:
        with contextlib.suppress(OSError):
            (out_dir / name).unlink(missing_ok=True)
    if created:
        with contextlib.suppress(OSError):
            out_dir.rmdir()


def _write(out_dir, ds, obs, frames_how, source, window, title, only, plt, dpi, progress):
    """Draw the figures into ``out_dir`` and write the page (the body of :func:`report`)."""
    ctx = _Context(ds, obs, window)
    if title is None:
        title = "granflow report"
        if isinstance(source, (str, os.PathLike)):
            title += f": {pathlib.Path(source).name}"

    figures: list[Figure] = []
    for name, caption, draw in _figure_specs():
        if only and name not in only:
            continue
        t0 = _time.perf_counter()
        entry = Figure(name, caption)
        before = set(plt.get_fignums())
        try:
            fig = draw(ctx)
            if isinstance(fig, tuple):  # (figure, numbers for the page)
                fig, entry.details = fig
            path = out_dir / f"{name}.png"
            fig.savefig(path, dpi=dpi)
            entry.path = path
        except OSError:  # the folder, not the analysis: the whole report fails
            raise
        except _AnalysisError as exc:
            entry.note = str(exc)
        except Exception as exc:  # noqa: BLE001 - a failed figure is a note, not a crash
            entry.note = f"{type(exc).__name__}: {exc}"
            if os.environ.get("GRANFLOW_REPORT_DEBUG"):
                traceback.print_exc()
        finally:
            for num in set(plt.get_fignums()) - before:
                plt.close(num)
        entry.seconds = _time.perf_counter() - t0
        figures.append(entry)
        if progress:
            state = "ok" if entry.ok else f"note: {entry.note}"
            print(f"  {name:<30s} {entry.seconds:6.2f} s  {state}", flush=True)

    info = _info(ds, window, frames_how)
    index = out_dir / "index.html"
    index.write_text(_html(title, info, figures, out_dir), encoding="utf-8")
    # the same page as data, for scripts comparing runs
    summary = {"title": title, "info": info, "figures": [
        {"name": f.name, "caption": f.caption, "png": f.path.name if f.ok else None,
         "note": f.note, "details": f.details} for f in figures]}
    (out_dir / "report.json").write_text(json.dumps(summary, indent=1, ensure_ascii=False),
                                         encoding="utf-8")
    return Report(index=index, figures=figures)


def _command(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    source = args.runs[0] if len(args.runs) == 1 else args.runs
    first = args.first_frame
    if first != "auto":
        try:
            first = int(first)
        except ValueError:
            print(f"granflow report: error: --first-frame {first!r}: expected 'auto' or a "
                  "frame index (an integer)", file=sys.stderr)
            return 2
    try:
        rep = report(source, args.output, bin_size=args.bin_size, window=args.window,
                     first_frame=first, progress=not args.quiet)
    except (FileNotFoundError, ValueError, KeyError, OSError) as exc:
        text = str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)
        print(f"granflow report: error: {text.strip().splitlines()[0] if text.strip() else type(exc).__name__}",
              file=sys.stderr)
        return 2
    print(f"{len(rep.written)} figures, {len(rep.notes)} notes")
    print(rep.index)
    return 0


def add_parser(subparsers) -> None:
    """Register ``granflow report RUN.h5 [RUN.h5 ... | FOLDER] [-o DIR]``."""
    parser = subparsers.add_parser(
        "report",
        help="write the reference's figure set of a run or sweep as PNG + index.html",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("runs", nargs="+", help="run file(s) (.h5) or a sweep folder")
    parser.add_argument("-o", "--output", default=None,
                        help="output folder (default: <run>_report beside the run)")
    parser.add_argument("--bin-size", type=float, default=2.5,
                        help="bin edge in bead diameters (default 2.5)")
    parser.add_argument("--window", type=int, default=10,
                        help="snapshots pooled per window (default 10)")
    parser.add_argument("--first-frame", default="auto",
                        help="first snapshot to analyse: 'auto' (default, the steady state "
                             "granflow.features.steady_state detects) or a frame index")
    parser.add_argument("-q", "--quiet", action="store_true", help="no per-figure lines")
    parser.set_defaults(func=_command)
