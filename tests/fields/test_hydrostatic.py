"""A lattice column in static equilibrium has p = ρ_bulk g depth (issue 3, test 7).

Simple cubic packing of touching beads (spacing d): nx columns between two side walls,
ny rows periodic along y (the seam contacts use the minimum image), nz layers on a
floor. Contact forces solve static equilibrium exactly: a vertical contact between layers
k and k+1 carries the weight of the layers above, (nz - 1 - k) m g; the floor carries
nz m g. Lateral contacts (x, with the walls, and y, across the seam) carry the vertical
load at their depth, (nz - k - 1/2) m g, so the stress is isotropic (hydrostatic).

With bins one bead layer thick, edges at z = k d, each bin holds half of the two
vertical segments it cuts and its layer's lateral contacts, so the bin-averaged stress is
σ = -ρ_bulk g depth I at the bin centre *exactly* (ρ_bulk = m/d³, the density the fields
return), bottom and top bins included: compared to round-off (rtol 1e-12).
"""

from __future__ import annotations

import numpy as np

from granflow.fields import Grid, derive, frame_moments, moments_to_dataset

G = 9.81


def _column(nx=4, ny=3, nz=7, d=0.003, rho=2500.0):
    m = rho * np.pi * d**3 / 6
    idx = np.arange(nx * ny * nz).reshape(nx, ny, nz)
    gi, gj, gk = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    pos = np.c_[(gi.ravel() + 0.5) * d, (gj.ravel() + 0.5) * d, (gk.ravel() + 0.5) * d]
    period = ny * d
    pairs, force = [], []

    def lateral(k):
        return (nz - k - 0.5) * m * G

    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                a = idx[i, j, k]
                if k + 1 < nz:  # a below, b above: b pushes a down
                    pairs.append((a, idx[i, j, k + 1]))
                    force.append((0.0, 0.0, -(nz - 1 - k) * m * G))
                if i + 1 < nx:  # b to the right pushes a towards -x
                    pairs.append((a, idx[i + 1, j, k]))
                    force.append((-lateral(k), 0.0, 0.0))
                pairs.append((a, idx[i, (j + 1) % ny, k]))  # across the seam when j = ny-1
                force.append((0.0, -lateral(k), 0.0))
    pairs = np.array(pairs)
    force = np.array(force)
    branch = pos[pairs[:, 0]] - pos[pairs[:, 1]]
    branch[:, 1] -= period * np.round(branch[:, 1] / period)
    # walls: floor under layer 0, side walls at x = 0 and x = nx d
    wb, wf, wbr = [], [], []
    for i in range(nx):
        for j in range(ny):
            wb.append(idx[i, j, 0])
            wf.append((0.0, 0.0, nz * m * G))
            wbr.append((0.0, 0.0, d / 2))
    for j in range(ny):
        for k in range(nz):
            wb.append(idx[0, j, k])
            wf.append((lateral(k), 0.0, 0.0))
            wbr.append((d / 2, 0.0, 0.0))
            wb.append(idx[nx - 1, j, k])
            wf.append((-lateral(k), 0.0, 0.0))
            wbr.append((-d / 2, 0.0, 0.0))
    walls = np.array(wb), np.array(wf), np.array(wbr)
    return dict(
        pos=pos,
        m=m,
        d=d,
        rho=rho,
        period=period,
        pairs=pairs,
        force=force,
        branch=branch,
        walls=walls,
        n=(nx, ny, nz),
    )


def test_the_column_is_in_static_equilibrium():
    c = _column()
    net = np.zeros_like(c["pos"])
    np.add.at(net, c["pairs"][:, 0], c["force"])
    np.add.at(net, c["pairs"][:, 1], -c["force"])
    np.add.at(net, c["walls"][0], c["walls"][1])
    net[:, 2] -= c["m"] * G
    np.testing.assert_allclose(net, 0.0, atol=1e-12 * c["m"] * G * c["n"][2])


def test_pressure_rises_linearly_with_depth_as_rho_bulk_g_depth():
    c = _column()
    nx, ny, nz = c["n"]
    d = c["d"]
    grid = Grid(np.array([0.0, 2 * d, nx * d]), np.arange(nz + 1) * d, c["period"])
    wb, wf, wbr = c["walls"]
    mom = frame_moments(
        grid,
        c["pos"],
        np.zeros_like(c["pos"]),
        np.full(len(c["pos"]), d / 2),
        np.full(len(c["pos"]), c["m"]),
        c["pairs"],
        c["force"],
        c["branch"],
        period=c["period"],
        wall_bead=wb,
        wall_force=wf,
        wall_branch=wbr,
    )
    f = derive(
        moments_to_dataset([mom], grid, [0.0], [0]), bead_diameter=d, particle_density=c["rho"]
    ).isel(time=0)
    rho_bulk = f.density.values
    np.testing.assert_allclose(rho_bulk, c["m"] / d**3, rtol=1e-13)
    np.testing.assert_allclose(f.packing_fraction.values, np.pi / 6, rtol=1e-12)  # simple cubic
    depth = nz * d - f.z.values
    want = rho_bulk * G * depth[None, :]
    np.testing.assert_allclose(f.pressure.values, want, rtol=1e-12)
    # hydrostatic: isotropic, no shear stress, friction 0
    for a in range(3):
        np.testing.assert_allclose(f.stress.values[..., a, a], -want, rtol=1e-12)
    np.testing.assert_allclose(f.shear_stress.values, 0.0, atol=1e-12 * want.max())
    # dp/dz = -ρ_bulk g, a straight line
    slope = np.polyfit(f.z.values, f.pressure.values[0], 1)[0]
    assert abs(slope / (-rho_bulk[0, 0] * G) - 1) < 1e-12
