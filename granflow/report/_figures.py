"""The figures of a report: the :data:`FIGURES` table and one function per figure.

The figures are those of the thesis (chapters 5–7): maps of |v|, |σk|, |σc|, |τ|, p, φ,
|L|, |S_L|/|L|, I, div v, |D_vol|/|D_dev| and θ with the drum outline; the equilibrium and
free surfaces over |v|; the slices of the flowing layer; μ(I) and φ(I) with their fitted
laws (one point per bin, the samples the fits use); θ histograms; the thickness–flux power
law and the ellipse of the dynamic angle of repose; and the head, shoulder and
centre-of-mass series. A sweep (an ``rpm`` dimension) gets the 3 × 3 panel layout of the
reference, one panel per speed on a shared colour scale.

Each figure function takes the :class:`~granflow.report._context.Context` and returns a
matplotlib Figure, or (Figure, text) where the text holds the fitted numbers shown under
it. :func:`draw_figures` turns a failure into a :class:`Figure` note, never a crash.
"""

from __future__ import annotations

import os
import pathlib
import time as _time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._context import AnalysisError, Context

__all__ = ["FIGURES", "Figure", "draw_figures"]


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
        """Whether the PNG was written."""
        return self.path is not None


def _plt():
    import matplotlib.pyplot as plt

    return plt


_MAPS = [
    (
        "map_speed",
        "speed",
        "Speed |v| of the bins, mean over the pooled windows (thesis Fig. 5.2).",
    ),
    (
        "map_stress_kinetic",
        "stress_kinetic_norm",
        "Magnitude of the kinetic stress |σk| (log scale; Fig. 5.3): large only in the "
        "collisional flowing layer.",
    ),
    (
        "map_stress_contact",
        "stress_contact_norm",
        "Magnitude of the contact stress |σc| (Fig. 5.4): it grows with depth.",
    ),
    (
        "map_shear_stress",
        "shear_stress_norm",
        "Magnitude of the shear stress |τ| = |σ + pI| (Fig. 5.5).",
    ),
    ("map_pressure", "pressure", "Pressure p = −tr σ / 3 (tension-positive stress)."),
    (
        "map_packing_fraction",
        "packing_fraction",
        "Packing fraction φ from the exact sphere ∩ bin volumes.",
    ),
    (
        "map_velocity_gradient",
        "velocity_gradient_norm",
        "Magnitude of the velocity gradient |L| from the regression in each bin.",
    ),
    (
        "map_velocity_gradient_error",
        "velocity_gradient_relative_error",
        "Relative standard error of the regression |S_L| / |L| (log scale).",
    ),
    (
        "map_inertial_number",
        "inertial_number",
        "Inertial number I = √2 |D| d √(ρp / p) (log scale); quasi-static below 1e-2, "
        "collisional above 0.2.",
    ),
    (
        "map_divergence",
        "divergence",
        "Divergence of the velocity div v = tr D (Fig. 6.1): the incompressibility test.",
    ),
    (
        "map_compressibility",
        "compressibility",
        "Volumetric over deviatoric strain rate |D_vol| / |D_dev| (log scale): ≪ 1 where "
        "the flow is incompressible.",
    ),
    (
        "map_coaxiality",
        "coaxiality",
        "Coaxiality θ (degrees) between the principal directions of τ and D in the (x, z) "
        "plane (Fig. 6.4); blank where either has repeated eigenvalues.",
    ),
]


def _map_figure(quantity_name: str):
    def draw(ctx: Context):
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


def _features(ctx: Context, rpm, ds):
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


def _slices(ctx: Context, rpm, ds):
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
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(4.2 * ncols, 3.8 * nrows), squeeze=False, layout="constrained"
    )
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    return fig, list(axes.flat)[:n]


def _title(ax, rpm, extra: str = ""):
    parts = [f"{float(rpm):g} rpm"] if rpm is not None else []
    if extra:
        parts.append(extra)
    if parts:
        ax.set_title(", ".join(parts), fontsize="medium")


def _draw_surfaces(ctx: Context):
    from granflow import plot

    runs = ctx.runs()
    fig, axes = _axes_grid(len(runs))
    for k, (ax, (rpm, ds)) in enumerate(zip(axes, runs)):
        free, eq, centre = _features(ctx, rpm, ds)
        feats = [eq, free] + ([centre] if centre is not None else [])
        plot.plot_features(ds, *feats, ax=ax, legend=(k == 0))
        _title(ax, rpm)
    return fig


def _draw_slices(ctx: Context):
    from granflow import plot

    runs = ctx.runs()
    fig, axes = _axes_grid(len(runs))
    for k, (ax, (rpm, ds)) in enumerate(zip(axes, runs)):
        free, eq, _ = _features(ctx, rpm, ds)
        plot.plot_features(ds, free, eq, _slices(ctx, rpm, ds), ax=ax, legend=(k == 0))
        _title(ax, rpm)
    return fig


def _draw_law(ctx: Context, family: str):
    """μ(I) or φ(I), one point per bin as fitted, with every law that could be fitted."""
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
        ax.set_title(
            "not fitted: " + ", ".join(f.split(" (")[0] for f in failures), fontsize="small"
        )
    lines = []
    for law, fit in fits.items():
        pars = ", ".join(
            f"{p} = {float(v):.4g} ± {float(e):.2g}"
            for p, v, e in zip(fit["param"].values, fit["value"].values, fit["stderr"].values)
        )
        lines.append(f"{law:<12s} {pars}   RMSE {float(fit['rmse']):.4g}, n = {int(fit['n'])} bins")
    lines += [f"{f.split(' (')[0]:<12s} not fitted: {f.split(' (', 1)[1][:-1]}" for f in failures]
    # every law is fitted to the same selection, so one grouping line serves them all
    groupings = sorted({str(fit.attrs.get("grouping", "")) for fit in fits.values()} - {""})
    lines += [f"samples: {g}" for g in groupings]
    return fig, "\n".join(lines)


def _draw_coaxiality_histogram(ctx: Context):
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


def _draw_scaling(ctx: Context):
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
        lines.append(
            f"{head}m = {v['m']:.3f} (95 % CI {lo:.3f} – {hi:.3f}), a = {v['a']:.3g}, "
            f"<v_t> ~ h^{2 * v['m'] - 1:.2f}, n = {int(fit['n'])} slices"
        )
    return "\n".join(lines)


def _draw_ellipse(ctx: Context):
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
        lines.append(
            f"{head}dynamic angle of repose {angle:.2f}°, semi-axes "
            f"{float(rep['semi_major']) * 1e3:.1f} mm × {float(rep['semi_minor']) * 1e3:.1f} mm"
        )
    return fig, "\n".join(lines)


def _draw_series(ctx: Context):
    from granflow import features, plot

    if not ctx.observables:
        raise KeyError("no /observables series in the run file(s) (head, shoulder, centre_of_mass)")
    fig, axes = _axes_grid(len(ctx.observables))
    lines = []
    for ax, (rpm, obs) in zip(axes, ctx.observables):
        head = f"{float(rpm):g} rpm: " if rpm is not None else ""
        try:
            steady = features.steady_state(obs)
            lines.append(
                f"{head}steady from frame {int(steady['first_frame'])} "
                f"(t = {float(steady['first_time']):.4g} s)"
            )
        except Exception as exc:  # noqa: BLE001 - a run still settling: no marker
            steady = None
            lines.append(f"{head}no steady state detected: {exc}")
        plot.plot_settling(obs, steady, ax=ax)
        _title(ax, rpm)
    if len(axes) == 1:
        fig.set_size_inches(6.4, 4.2)
    return fig, "\n".join(lines)


def _figure_specs() -> list[tuple[str, str, Callable[[Context], Any]]]:
    specs = [(name, caption, _map_figure(q)) for name, q, caption in _MAPS]
    specs += [
        (
            "surfaces",
            "Equilibrium surface (white: minimum |v| along lines through the bed, "
            "thesis Algorithm 2) and free surface (red dashed: upper boundary of the occupied "
            "bins) over |v| (Fig. 7.1).",
            _draw_surfaces,
        ),
        (
            "slices",
            "The 20 slices through the middle 80 % of the flowing layer (s = 10), "
            "normal to the free surface, over |v|.",
            _draw_slices,
        ),
        (
            "friction_law",
            "Effective friction μ = |τ|_J / p (Jop's norm) against the inertial "
            "number, one point per bin (its mean over the pooled windows that pass the "
            "selection): the samples the laws are fitted to. Coloured by θ, with the fitted "
            "linear (da Cruz), sigmoid (Jop) and log-linear laws; below, each law's "
            "parameters, n (bins fitted) and how the samples were grouped.",
            lambda c: _draw_law(c, "friction"),
        ),
        (
            "packing_law",
            "Packing fraction φ against the inertial number, one point per bin "
            "(its mean over the pooled windows that pass the selection), as fitted, with the "
            "fitted linear, power (Hatano) and exponential (Pathmathas) laws; below, n (bins "
            "fitted) and the grouping.",
            lambda c: _draw_law(c, "packing"),
        ),
        (
            "coaxiality_histogram",
            "Histogram of the coaxiality θ on logarithmic bins (Fig. 6.8).",
            _draw_coaxiality_histogram,
        ),
        (
            "scaling",
            "Thickness–flux scaling √Q* = a (h/d)^m along the slices, with the 95 % "
            "interval of m (Table 7.1).",
            _draw_scaling,
        ),
        (
            "ellipse",
            "Ellipse fitted to the equilibrium surface (Halir & Flusser); the angle "
            "of its semi-major axis is the global dynamic angle of repose.",
            _draw_ellipse,
        ),
        (
            "settling",
            "Head H_h (max z of the beads), departure shoulder H_d (max z of the beads "
            "touching the drum) and centre of mass H_c against time (thesis §3.4.3).",
            _draw_series,
        ),
    ]
    return specs


FIGURES: tuple[str, ...] = tuple(name for name, _, _ in _figure_specs())
"""Names (PNG stems) of the figures a report writes, in order."""


def draw_figures(
    ctx: Context,
    out_dir: pathlib.Path,
    *,
    only: Sequence[str] | None = None,
    dpi: int = 100,
    progress: bool = False,
) -> list[Figure]:
    """Draw every figure of :data:`FIGURES` (or ``only`` those) into ``out_dir`` as PNGs.

    Parameters
    ----------
    ctx : Context
        The opened data.
    out_dir : pathlib.Path
        An existing folder; each figure is written to ``<name>.png``.
    only : sequence of str, optional
        Names of the figures to draw.
    dpi : int
        Resolution of the PNGs.
    progress : bool
        Print one line per figure.

    Returns
    -------
    list of Figure
        One entry per figure drawn or replaced by a note, in the order of :data:`FIGURES`.

    Raises
    ------
    OSError
        When a PNG cannot be written: the folder, not the data, is at fault.
    """
    plt = _plt()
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
        except AnalysisError as exc:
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
    return figures
