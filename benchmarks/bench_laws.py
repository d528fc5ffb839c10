"""``granflow bench laws``: cost of the flow features and scaling fits on one pooled Dataset.

The Dataset is the analytic synthetic drum of ``tests/features/_drum_fields.py`` on the
reference's geometry (450 mm drum, 3 mm beads, bins of 2.5 d: a 60 x 60 grid), pooled over
``--time`` entries with velocity noise. Each step is timed alone (best of ``--repeat``) and
the full pipeline (surfaces, centre, slices for one scenario, fits, rising flux, repose)
together; the 16-scenario Table 7.1 is timed separately. Ratios are to the full pipeline.

Usage: ``granflow bench laws [--radius 0.225] [--time 10] [--repeat 5]``
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time


def _timeit(fn, repeat):
    best = float("inf")
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="granflow bench laws",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--radius", type=float, default=0.225, help="drum radius (m)")
    parser.add_argument("--time", type=int, default=10, help="time entries pooled")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)

    here = pathlib.Path(__file__).resolve().parent.parent / "tests" / "features"
    sys.path.insert(0, str(here))
    from _drum_fields import drum  # the test suite's synthetic drum, on the path above

    import granflow.features as feat

    ds, tr = drum(drum_radius=args.radius, n_time=args.time, noise=0.01, ratio=9.0)
    ds = ds.load()

    def pipeline():
        fs = feat.free_surface(ds)
        es = feat.equilibrium_surface(ds, free=fs)
        cc = feat.centre_of_circulation(ds, equilibrium=es)
        sl = feat.slices(ds, s=10, free=fs, equilibrium=es)
        fit = feat.fit_scaling(sl)
        rf = feat.rising_flux(ds, free=fs, equilibrium=es, centre=cc)
        rep = feat.dynamic_repose(es)
        return fs, es, cc, sl, fit, rf, rep

    t_all, (fs, es, cc, sl, fit, rf, rep) = _timeit(pipeline, args.repeat)
    steps = [
        ("free_surface (occupied, Delaunay)", lambda: feat.free_surface(ds)),
        ("free_surface (packing iso-line)", lambda: feat.free_surface(ds, method="packing")),
        ("equilibrium_surface (n=50)", lambda: feat.equilibrium_surface(ds, free=fs)),
        ("centre_of_circulation", lambda: feat.centre_of_circulation(ds, equilibrium=es)),
        ("slices (n=20, s=10)", lambda: feat.slices(ds, s=10, free=fs, equilibrium=es)),
        ("fit_scaling", lambda: feat.fit_scaling(sl)),
        ("rising_flux", lambda: feat.rising_flux(ds, free=fs, equilibrium=es, centre=cc)),
        ("dynamic_repose (ellipse fit)", lambda: feat.dynamic_repose(es)),
    ]
    nx, nz = ds.sizes["x"], ds.sizes["z"]
    print(f"grid {nx} x {nz} bins, {ds.sizes['time']} time entries pooled, best of {args.repeat}")
    print(f"{'step':40s} {'seconds':>10s} {'ratio':>8s}")
    for name, fn in steps:
        t, _ = _timeit(fn, args.repeat)
        print(f"{name:40s} {t:10.4f} {t / t_all:8.2f}")
    print(f"{'full pipeline (one scenario)':40s} {t_all:10.4f} {1.0:8.2f}")
    t_tab, _ = _timeit(lambda: feat.scaling_table(ds), max(1, args.repeat // 2))
    print(f"{'scaling_table (16 scenarios)':40s} {t_tab:10.4f} {t_tab / t_all:8.2f}")
    print()
    print(
        f"results: m = {float(fit.value.sel(param='m')):.3f} "
        f"[{float(fit.ci_low.sel(param='m')):.3f}, {float(fit.ci_high.sel(param='m')):.3f}], "
        f"repose = {float(rep.repose):.2f} deg (built {tr.beta * 180 / 3.141592653589793:.1f}), "
        f"Q_u = {float(rf.rising_flux):.2f} (built {tr.rising_flux:.2f})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
