"""A bed settled by granflow's engine: stress rising linearly with depth (issue 3, test 7).

Slow (~20 s of CPU): 586 glass beads settle for 0.5 s in a 60 mm drum at rest (softened
contacts, tc = 0.4 ms, as the laws tests use). The last 4 snapshots are pooled. Vertical
equilibrium gives d(-σ_zz)/d(-z) = ρ_bulk g where the walls carry no shear; a curved drum
wall and the Janssen-like arching of a frictional packing let the slope differ, so the
test asks a straight line (|correlation| > 0.95 over the occupied bins) and a slope within
20 % of ρ_bulk g, with ρ_bulk the mean density of the bins entirely in the bed. The
synthetic lattice column (test_hydrostatic.py) checks the same law exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

G = 9.81


@pytest.mark.slow
def test_settled_bed_pressure_rises_linearly_with_depth(tmp_path):
    import granflow as gf
    from granflow.fields import pool

    glass = gf.Material(
        density=2500,
        friction=0.5,
        restitution_normal=0.56,
        restitution_tangential=0.46,
        contact_duration=4e-4,
    )
    steel = gf.Material(
        density=7800,
        friction=0.95,
        restitution_normal=0.46,
        restitution_tangential=0.46,
        contact_duration=4e-4,
    )
    scene = gf.Scene.drum(
        rpm=0,
        drum_diameter=0.06,
        drum_length=0.012,
        fill=0.4,
        seed=0,
        material=glass,
        drum_material=steel,
        speed=0.02,
    )
    path = tmp_path / "settled.h5"
    gf.simulate(scene, path, duration=0.5, snapshot_every=2500, progress=False, threads=1)
    ds = gf.open(path, bin_size=2.0)
    p = pool(ds.isel(time=slice(-4, None)), time=4).isel(time=0)
    # settled: the mean speed is tiny compared with sqrt(g d)
    speed = np.sqrt((p.velocity**2).sum("i")).where(p["bead_count"] > 0)
    assert float(speed.max()) < 0.02 * np.sqrt(G * 0.003)
    occupied = (p.inside & (p["bead_count"] >= 20)).values
    full = occupied & (p.packing_fraction.values > 0.5)
    rho_bulk = float(p.density.values[full].mean())
    z = np.broadcast_to(p.z.values[None, :], occupied.shape)[occupied]
    szz = -p.stress.sel(i="z", j="z").values[occupied]
    pres = p.pressure.values[occupied]
    assert np.corrcoef(z, szz)[0, 1] < -0.95 and np.corrcoef(z, pres)[0, 1] < -0.95
    slope = -np.polyfit(z, szz, 1)[0]
    assert slope == pytest.approx(rho_bulk * G, rel=0.2)
    assert (pres > 0).all() and np.isfinite(p.friction.values[occupied]).all()
