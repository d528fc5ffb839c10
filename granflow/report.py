"""``granflow report``: the reference study's figure set for one run or a sweep, as HTML.

:func:`report` opens a run (or the runs of a sweep), pools its snapshots into windows,
derives the fields, runs the analyses of :mod:`granflow.laws` and writes one PNG per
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
import html
import os
import pathlib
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
            return ds
        from granflow import fields

        return fields.pool(ds, time=min(self.window, n))

    def runs(self) -> list[tuple[Any, xr.Dataset]]:
        """(rpm or None, pooled Dataset of that run) for each run."""
        p = self.pooled
        if not self.sweep:
            return [(p.attrs.get("drum_rpm"), p)]
        return [(float(r), p.sel(rpm=r)) for r in p["rpm"].values]

    def steady(self, ds: xr.Dataset) -> xr.Dataset:
        """Mean over the pooled windows (fields of the whole steady run)."""
        if "time" not in ds.dims:
            return ds
        with np.errstate(invalid="ignore"):
            out = ds.mean("time", skipna=True, keep_attrs=True)
        for name in ds.data_vars:
            out[name].attrs = ds[name].attrs
        return out


def _open(source, *, bin_size: float, first_frame: int | None, chunks=None):
    """(Dataset, [(rpm, observables)]) for a path, several paths, a folder or a Dataset."""
    from granflow.plot import read_observables

    if isinstance(source, xr.Dataset):
        return source, []
    if isinstance(source, (str, os.PathLike)) and pathlib.Path(source).is_dir():
        paths = sorted(pathlib.Path(source).glob("*.h5"))
        if not paths:
            raise FileNotFoundError(
                f"{source}: no .h5 run files in this folder; expected the runs of a "
                "`granflow sweep` (rpm*.h5) or pass the run file itself"
            )
        source = paths
    if isinstance(source, (str, os.PathLike)):
        path = pathlib.Path(source)
        if not path.is_file():
            raise FileNotFoundError(
                f"{path}: no such run file; expected an H5MD file written by "
                "granflow.simulate (granflow simulate ... -o run.h5)"
            )
        import granflow

        frames = None if not first_frame else slice(first_frame, None)
        ds = granflow.open(path, bin_size=bin_size, frames=frames, chunks=chunks)
        obs = []
        try:
            obs.append((ds.attrs.get("drum_rpm"), read_observables(path)))
        except Exception:  # noqa: BLE001 - the settling figure will say it is missing
            pass
        return ds, obs
    paths = [pathlib.Path(p) for p in source]
    from granflow.sweep import open_sweep

    ds = open_sweep(paths, bin_size=bin_size, first_frame=first_frame, chunks=chunks)
    obs = []
    for p in paths:
        try:
            o = read_observables(p)
            obs.append((o.attrs.get("drum_rpm"), o))
        except Exception:  # noqa: BLE001
            pass
    return ds, obs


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
        da = plot.quantity(ds, quantity_name)
        radius = ds.attrs.get("drum_radius")
        if ctx.sweep:
            return plot.panels(da, "rpm", drum_radius=radius)
        ax = plot.map(da, drum_radius=radius)
        rpm = ds.attrs.get("drum_rpm")
        if rpm is not None:
            ax.set_title(f"{float(rpm):g} rpm")
        return ax.figure

    return draw


def _surfaces(ctx: _Context, rpm, ds):
    from granflow import laws

    def compute():
        mean = ctx.steady(ds)
        return laws.equilibrium_surface(mean), laws.free_surface(mean)

    return ctx.cached(f"surfaces:{rpm}", compute)


def _xz(obj) -> tuple[np.ndarray, np.ndarray]:
    """x and z arrays (m) of a surface or curve object of granflow.laws."""
    if isinstance(obj, xr.Dataset):
        return np.asarray(obj["x"].values, float), np.asarray(obj["z"].values, float)
    if isinstance(obj, xr.DataArray):
        if "z" in obj.coords and obj.ndim == 1:
            return np.asarray(obj["x"].values, float), np.asarray(obj.values, float)
    raise TypeError(f"cannot read x, z points from a {type(obj).__name__}")


def _axes_grid(n: int, size=3.2):
    plt = _plt()
    ncols = min(3, n)
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(size * ncols + 0.6, size * nrows),
                             squeeze=False, layout="constrained")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    return fig, list(axes.flat)[:n]


def _speed_background(ax, ds, ctx):
    from granflow import plot

    mean = ctx.steady(ds)
    plot.map(plot.quantity(mean, "speed"), ax, drum_radius=ds.attrs.get("drum_radius"),
             colorbar=False)


def _draw_surfaces(ctx: _Context):
    runs = ctx.runs()
    fig, axes = _axes_grid(len(runs))
    for ax, (rpm, ds) in zip(axes, runs):
        eq, free = _surfaces(ctx, rpm, ds)
        _speed_background(ax, ds, ctx)
        ax.plot(*_xz(eq), "w-", lw=2, label="equilibrium surface")
        ax.plot(*_xz(free), "r--", lw=2, label="free surface")
        if rpm is not None:
            ax.set_title(f"{rpm:g} rpm")
    axes[0].legend(loc="lower left", fontsize="x-small")
    return fig


def _slices(ctx: _Context, rpm, ds):
    from granflow import laws

    return ctx.cached(f"slices:{rpm}", lambda: laws.slices(ctx.steady(ds), s=10, n=20,
                                                          normal_to="free"))


def _draw_slices(ctx: _Context):
    runs = ctx.runs()
    fig, axes = _axes_grid(len(runs))
    for ax, (rpm, ds) in zip(axes, runs):
        sl = _slices(ctx, rpm, ds)
        _speed_background(ax, ds, ctx)
        _plot_slice_segments(ax, sl)
        if rpm is not None:
            ax.set_title(f"{rpm:g} rpm")
    return fig


def _plot_slice_segments(ax, sl: xr.Dataset):
    names = [("x_start", "z_start", "x_end", "z_end"), ("x0", "z0", "x1", "z1")]
    for a, b, c, d in names:
        if all(n in sl for n in (a, b, c, d)):
            for k in range(sl.sizes["slice"]):
                ax.plot([float(sl[a][k]), float(sl[c][k])], [float(sl[b][k]), float(sl[d][k])],
                        "w-", lw=1)
            return
    raise KeyError(
        "slices Dataset has no segment end points (expected x_start, z_start, x_end, z_end "
        f"on dim 'slice'); got {list(sl.data_vars)}"
    )


def _scatter_data(ctx: _Context, yname: str):
    """Per run: (rpm, I, y, θ) of the finite bins inside the drum, over all windows."""
    out = []
    for rpm, ds in ctx.runs():
        sel = ds
        if "inside" in sel.coords:
            sel = sel.where(sel["inside"])
        I = np.asarray(sel["inertial_number"].values, float).ravel()
        y = np.asarray(sel[yname].values, float).ravel()
        th = (np.asarray(sel["coaxiality"].values, float).ravel() if "coaxiality" in sel
              else np.full_like(I, np.nan))
        ok = np.isfinite(I) & np.isfinite(y) & (I > 0)
        out.append((rpm, I[ok], y[ok], th[ok]))
    return out


def _evaluate(law_family: str, law: str, params: dict[str, float], I: np.ndarray):
    try:  # the laws engineer's evaluation, when it exists
        from granflow.laws import evaluate

        return np.asarray(evaluate(law, I, params), float)
    except (ImportError, TypeError, KeyError, ValueError):
        pass
    p = params
    if law_family == "friction":
        if law == "linear":
            return p["mu_min"] + p["b"] * I
        if law == "jop":
            return p["mu1"] + (p["mu2"] - p["mu1"]) / (p["I0"] / I + 1.0)
        if law == "loglinear":
            return p["c"] + p["d"] * np.log(I) + p["e"] * I
    else:
        if law == "linear":
            return p["phi_max"] - p["a"] * I
        if law == "power":
            return p["phi_max"] - p["b"] * I ** p["c"]
        if law == "exponential":
            return p["phi_max"] * np.exp(-p["d"] * I ** p["f"])
    raise KeyError(f"unknown {law_family} law {law!r}")


def _fit_params(fit: xr.Dataset) -> dict[str, float]:
    return {str(k): float(v) for k, v in zip(fit["param"].values, fit["value"].values)}


def _draw_law(ctx: _Context, family: str):
    from granflow import laws

    plt = _plt()
    yname = "friction" if family == "friction" else "packing_fraction"
    law_names = ("linear", "jop", "loglinear") if family == "friction" else (
        "linear", "power", "exponential")
    fitter = laws.fit_friction if family == "friction" else laws.fit_packing
    data = _scatter_data(ctx, yname)
    n_points = sum(len(d[1]) for d in data)
    if n_points == 0:
        raise ValueError(f"no bin has both a finite inertial number and {yname}")
    fig, ax = plt.subplots(figsize=(6.4, 4.6), layout="constrained")
    if ctx.sweep:
        cmap = plt.get_cmap("viridis", len(data))
        for k, (rpm, I, y, _) in enumerate(data):
            ax.scatter(I, y, s=4, color=cmap(k), alpha=0.5, label=f"{rpm:g} rpm")
    else:
        rpm, I, y, th = data[0]
        sc = ax.scatter(I, y, s=5, c=th, cmap="cividis", vmin=0, vmax=45, alpha=0.7)
        fig.colorbar(sc, ax=ax, label="coaxiality θ (degree)")
    allI = np.concatenate([d[1] for d in data])
    grid = np.geomspace(max(allI.min(), 1e-8), allI.max(), 200)
    fits_text = []
    failures = []
    for law, style in zip(law_names, ("--", "-", ":")):
        try:
            fit = fitter(ctx.pooled, law=law)
        except Exception as exc:  # noqa: BLE001 - one failed law is a legend entry
            failures.append(f"{law}: {exc}")
            continue
        params = _fit_params(fit)
        rmse = float(fit["rmse"]) if "rmse" in fit else float("nan")
        label = f"{law}: " + ", ".join(f"{k}={v:.3g}" for k, v in params.items())
        ax.plot(grid, _evaluate(family, law, params, grid), style, color="k", lw=1.5,
                label=f"{label} (RMSE {rmse:.3g})")
        fits_text.append(label)
    if not fits_text:
        plt.close(fig)
        raise ValueError("every fit failed: " + "; ".join(failures))
    ax.set_xscale("log")
    ax.set_xlabel("inertial number I")
    ax.set_ylabel("effective friction μ = |τ|_J / p" if family == "friction"
                  else "packing fraction φ")
    ax.legend(fontsize="x-small", loc="best")
    if failures:
        ax.set_title("not fitted: " + "; ".join(f.split(":")[0] for f in failures),
                     fontsize="small")
    return fig


def _draw_coaxiality_histogram(ctx: _Context):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.2), layout="constrained")
    bins = np.geomspace(1e-2, 45.0, 31)
    drawn = 0
    for rpm, ds in ctx.runs():
        th = ds["coaxiality"]
        if "inside" in th.coords:
            th = th.where(th["inside"])
        th = np.asarray(th.values, float).ravel()
        th = th[np.isfinite(th)]
        if th.size == 0:
            continue
        ax.hist(np.clip(th, bins[0], bins[-1]), bins=bins, histtype="step", lw=1.5,
                density=False, label=f"{rpm:g} rpm" if rpm is not None else None)
        drawn += 1
    if not drawn:
        plt.close(fig)
        raise ValueError("no bin has a defined coaxiality (all NaN)")
    ax.set_xscale("log")
    ax.set_xlabel("coaxiality θ (degree)")
    ax.set_ylabel("bins × windows")
    if any(r is not None for r, _ in ctx.runs()):
        ax.legend(fontsize="x-small")
    return fig


def _draw_scaling(ctx: _Context):
    from granflow import laws

    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.4), layout="constrained")
    runs = ctx.runs()
    cmap = plt.get_cmap("viridis", max(len(runs), 2))
    for k, (rpm, ds) in enumerate(runs):
        sl = _slices(ctx, rpm, ds)
        fit = laws.fit_scaling(sl)
        d = float(ds.attrs.get("bead_diameter", 1.0))
        h = np.asarray(sl["thickness"].values, float) / d
        q = np.sqrt(np.asarray(sl["flux"].values, float))
        color = cmap(k) if ctx.sweep else "C0"
        p = _fit_params(fit)
        ax.loglog(h, q, "o", color=color, ms=4)
        hh = np.geomspace(np.nanmin(h), np.nanmax(h), 50)
        m = p["m"]
        ci = (f" [{float(fit['ci_low'].sel(param='m')):.2f}, "
              f"{float(fit['ci_high'].sel(param='m')):.2f}]") if "ci_low" in fit else ""
        lab = f"{rpm:g} rpm: " if rpm is not None else ""
        ax.loglog(hh, p["a"] * hh**m, "-", color=color, label=f"{lab}m = {m:.2f}{ci}")
    ax.set_xlabel("layer thickness h / d")
    ax.set_ylabel("√Q*,  Q* = ⟨v_t⟩ h / (d √(g d))")
    ax.legend(fontsize="x-small")
    return fig


def _draw_ellipse(ctx: _Context):
    from granflow import laws

    runs = ctx.runs()
    fig, axes = _axes_grid(len(runs))
    for ax, (rpm, ds) in zip(axes, runs):
        eq, _ = _surfaces(ctx, rpm, ds)
        x, z = _xz(eq)
        ok = np.isfinite(x) & np.isfinite(z)
        ell = laws.fit_ellipse(x[ok], z[ok])
        _speed_background(ax, ds, ctx)
        ax.plot(x, z, "w.", ms=4, label="equilibrium surface")
        t = np.linspace(0, 2 * np.pi, 200)
        a, b = float(ell["semi_major"]), float(ell["semi_minor"])
        ang = np.radians(float(ell["angle"]))
        cx, cz = float(ell["center_x"]), float(ell["center_z"])
        ex = cx + a * np.cos(t) * np.cos(ang) - b * np.sin(t) * np.sin(ang)
        ez = cz + a * np.cos(t) * np.sin(ang) + b * np.sin(t) * np.cos(ang)
        ax.plot(ex, ez, "r-", lw=1.2, label="fitted ellipse")
        ax.plot([cx - a * np.cos(ang), cx + a * np.cos(ang)],
                [cz - a * np.sin(ang), cz + a * np.sin(ang)], "r--", lw=1)
        title = f"repose {abs(np.degrees(ang)) % 180:.1f}°"
        ax.set_title(f"{rpm:g} rpm, {title}" if rpm is not None else title)
    axes[0].legend(loc="lower left", fontsize="x-small")
    return fig


def _draw_series(ctx: _Context):
    from granflow import plot

    if not ctx.observables:
        raise KeyError("no /observables series in the run file(s) (head, shoulder, "
                       "centre_of_mass)")
    if len(ctx.observables) == 1:
        ax = plot.series(ctx.observables[0][1])
        rpm = ctx.observables[0][0]
        if rpm is not None:
            ax.set_title(f"{float(rpm):g} rpm")
        return ax.figure
    fig, axes = _axes_grid(len(ctx.observables))
    for ax, (rpm, obs) in zip(axes, ctx.observables):
        plot.series(obs, ax)
        if rpm is not None:
            ax.set_title(f"{float(rpm):g} rpm")
    return fig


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
"""


def _html(title: str, info: dict[str, str], figures: list[Figure], out_dir: pathlib.Path) -> str:
    rows = "\n".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>"
                     for k, v in info.items())
    items = []
    for f in figures:
        cap = html.escape(f.caption)
        if f.ok:
            src = html.escape(f.path.relative_to(out_dir).as_posix())
            items.append(f'<figure id="{f.name}"><img src="{src}" alt="{html.escape(f.name)}">'
                         f"<figcaption><b>{html.escape(f.name)}</b>. {cap}</figcaption></figure>")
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


def _info(ds: xr.Dataset, window: int) -> dict[str, str]:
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
    info["pooling"] = f"windows of {window} snapshots"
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
    first_frame: int | None = None,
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
    first_frame : int, optional
        First snapshot to analyse (skip the settling transient); default all.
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
        path, or the note that replaced it.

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
    out_dir.mkdir(parents=True, exist_ok=True)

    ds, obs = _open(source, bin_size=bin_size, first_frame=first_frame)
    if isinstance(source, xr.Dataset) and first_frame:
        ds = ds.isel(time=slice(first_frame, None))
    if observables is not None:
        obs = [(observables.attrs.get("drum_rpm"), observables)]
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
            path = out_dir / f"{name}.png"
            fig.savefig(path, dpi=dpi)
            entry.path = path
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

    index = out_dir / "index.html"
    index.write_text(_html(title, _info(ds, window), figures, out_dir), encoding="utf-8")
    return Report(index=index, figures=figures)


def _command(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    source = args.runs[0] if len(args.runs) == 1 else args.runs
    try:
        rep = report(source, args.output, bin_size=args.bin_size, window=args.window,
                     first_frame=args.first_frame, progress=not args.quiet)
    except (FileNotFoundError, ValueError, KeyError) as exc:
        print(f"granflow report: error: {exc}")
        return 1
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
    parser.add_argument("--first-frame", type=int, default=None,
                        help="first snapshot to analyse (skip the settling transient)")
    parser.add_argument("-q", "--quiet", action="store_true", help="no per-figure lines")
    parser.set_defaults(func=_command)
