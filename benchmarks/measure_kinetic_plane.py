"""Issue 11, items 4 and 5, measured on the default demo drum (a measurement, not a timing).

Usage: ``python benchmarks/measure_kinetic_plane.py [RUN.h5]``. Without a path it simulates
the demo's run (:data:`granflow._demo.DEMO`: the default scene, 0.8 s, frames every 8 ms)
into ``demo/run.h5`` (reused when there). Frames from 0.4 s are pooled in windows of 10
snapshots (the report's pooling) and the fields derived three ways:

- ``old``: ``kinetic_stress="mean"``, ``shear_rate="full"`` (granflow before issue 11);
- ``new``: the defaults, ``kinetic_stress="mean"``, ``shear_rate="in_plane"``;
- ``reg``: ``kinetic_stress="regression"``, ``shear_rate="in_plane"``.

It prints the kinetic pressure and stress the regression option removes (Pa and relative
to p), the full/in-plane shear-rate ratio by shear band, and the report's μ(I) and φ(I) fits
under each. Bins: inside the drum with at least 40 bead samples a window; the flowing
layer is the bins with I >= 1e-2. The figures are quoted in docs/dataset.rst.
"""

from __future__ import annotations

import sys
import warnings

import numpy as np


def _q(arr, mask, name, unit=""):
    v = arr.where(mask).values.ravel()
    v = v[np.isfinite(v)]
    print(
        f"  {name}: median {np.median(v):.3g}{unit}, p90 {np.percentile(v, 90):.3g}, "
        f"max {v.max():.3g}{unit} (n = {v.size})"
    )


def main(argv=None) -> int:
    import granflow as gf
    from granflow import fields, laws
    from granflow._demo import DEMO
    from granflow.data import simulate_cached, steady_frame

    argv = sys.argv[1:] if argv is None else argv
    if argv:
        path = argv[0]
    else:
        path = simulate_cached({}, "demo/run.h5", DEMO["duration"], DEMO["snapshot_every"])
    ds = gf.open(path).isel(time=slice(steady_frame(path, settle=DEMO["settle"]), None))
    mom = fields.pool(ds, time=10).load()
    mom = mom[[v for v in mom.data_vars if v.startswith("moment_")]]
    old = fields.derive(mom, kinetic_stress="mean", shear_rate="full")
    new = fields.derive(mom)
    reg = fields.derive(mom, kinetic_stress="regression")
    occ = new.inside & (new.bead_count >= 40)
    flow = occ & (new.inertial_number >= 1e-2)
    print(
        f"{new.sizes['time']} windows; bin-windows: {int(occ.sum())} occupied, {int(flow.sum())} flowing"
    )

    print("item 4: kinetic stress about the mean minus about the regression")
    dp = new.pressure - reg.pressure
    dsig = np.sqrt(((new.stress_kinetic - reg.stress_kinetic) ** 2).sum(("i", "j")))
    for label, m in (("occupied", occ), ("flowing layer", flow)):
        print(label)
        _q(dp, m, "delta p", " Pa")
        _q(dsig, m, "|delta sigma_k|", " Pa")
        _q(dp / new.pressure, m, "delta p / p")
        _q(dsig / new.pressure, m, "|delta sigma_k| / p")
        _q(new.pressure, m, "p", " Pa")
        _q(abs(reg.friction / new.friction - 1), m, "|delta mu| / mu")

    print("item 5: shear rate, full tensor / in-plane block")
    ratio = old.shear_rate / new.shear_rate
    for lo, hi in ((0, 1), (1, 5), (5, 20), (20, np.inf)):
        _q(ratio, occ & (new.shear_rate >= lo) & (new.shear_rate < hi), f"{lo} <= gdot < {hi} s-1")
    _q(ratio, occ & (new.inertial_number < 1e-2), "I < 1e-2")
    _q(ratio, flow, "I >= 1e-2")

    print("the report's fits (laws.fit_friction / fit_packing, defaults)")
    for family, fitter in (("friction", laws.fit_friction), ("packing", laws.fit_packing)):
        for law in laws.law_names(family):
            print(family, law)
            for label, x in (("old", old), ("new", new), ("reg", reg)):
                try:
                    f = fitter(x, law=law)
                except Exception as exc:  # noqa: BLE001 - report the failure, go on
                    print(f"  {label}: not fitted ({exc})")
                    continue
                pars = ", ".join(
                    f"{p} = {float(v):.4g} ± {float(e):.2g}"
                    for p, v, e in zip(f["param"].values, f["value"].values, f["stderr"].values)
                )
                print(f"  {label}: {pars}; RMSE {float(f['rmse']):.4g}, n = {int(f['n'])}")
    return 0


if __name__ == "__main__":
    warnings.simplefilter("ignore", RuntimeWarning)
    raise SystemExit(main())
