"""Slow, obviously-correct references for the fields kernels (stumpy's tests/naive.py idea).

Each function recomputes a quantity by a different route than granflow.fields: explicit
loops over bins and particles, numpy least squares on the design matrix, nested adaptive
quadrature, sorting of edge crossings instead of Liang-Barsky clipping.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import integrate


def bin_of(grid, p):
    """(ix, iz) of the half-open bin holding point p, or None outside the grid."""
    ix = np.searchsorted(grid.x_edges, p[0], side="right") - 1
    iz = np.searchsorted(grid.z_edges, p[2], side="right") - 1
    if 0 <= ix < grid.nx and 0 <= iz < grid.nz:
        return int(ix), int(iz)
    return None


def members(grid, pos):
    """dict (ix, iz) -> indices of the particles whose centres lie in that bin."""
    out: dict = {}
    for k, p in enumerate(pos):
        b = bin_of(grid, p)
        if b is not None:
            out.setdefault(b, []).append(k)
    return {b: np.array(v) for b, v in out.items()}


def sphere_prism_volume(r, cx, cz, x0, x1, z0, z1):
    """V(ball ∩ [x0, x1] x R x [z0, z1]) by nested adaptive quadrature of the chord
    length, with substitutions that make both integrands smooth."""

    def area(x):  # cross-section at x: ∫ 2 sqrt(s^2 - (z - cz)^2) dz over the z range
        s2 = r * r - (x - cx) ** 2
        if s2 <= 0:
            return 0.0
        s = math.sqrt(s2)
        lo, hi = max(z0, cz - s), min(z1, cz + s)
        if hi <= lo:
            return 0.0
        ta = math.asin(max(-1.0, min(1.0, (lo - cz) / s)))
        tb = math.asin(max(-1.0, min(1.0, (hi - cz) / s)))
        val, _ = integrate.quad(
            lambda t: 2.0 * s2 * math.cos(t) ** 2, ta, tb, epsabs=1e-15, epsrel=1e-13
        )
        return val

    lo, hi = max(x0, cx - r), min(x1, cx + r)
    if hi <= lo:
        return 0.0
    # x = cx + r sin(phi); breakpoints where the chord ends cross z0 or z1
    pa = math.asin(max(-1.0, min(1.0, (lo - cx) / r)))
    pb = math.asin(max(-1.0, min(1.0, (hi - cx) / r)))
    pts = []
    for ze in (z0, z1):
        h = r * r - (ze - cz) ** 2
        if h > 0:
            for sgn in (-1.0, 1.0):
                xb = cx + sgn * math.sqrt(h)
                ph = math.asin(max(-1.0, min(1.0, (xb - cx) / r)))
                if pa < ph < pb:
                    pts.append(ph)
    val, _ = integrate.quad(
        lambda ph: area(cx + r * math.sin(ph)) * r * math.cos(ph),
        pa,
        pb,
        points=sorted(pts) or None,
        epsabs=1e-16,
        epsrel=1e-13,
        limit=400,
    )
    return val


def segment_weights(grid, p0, p1):
    """dict (ix, iz) -> fraction of the (x, z) segment p0 -> p1 in each bin, by sorting
    the parameters of all edge crossings and locating the midpoint of each piece."""
    d = p1 - p0
    ts = [0.0, 1.0]
    for axis, edges in ((0, grid.x_edges), (2, grid.z_edges)):
        if d[axis] != 0:
            for e in edges:
                t = (e - p0[axis]) / d[axis]
                if 0 < t < 1:
                    ts.append(t)
    ts = sorted(ts)
    out: dict = {}
    for ta, tb in zip(ts[:-1], ts[1:]):
        if tb <= ta:
            continue
        b = bin_of(grid, p0 + 0.5 * (ta + tb) * d)
        if b is not None:
            out[b] = out.get(b, 0.0) + (tb - ta)
    if not ts or (d[0] == 0 and d[2] == 0):  # a point in (x, z)
        b = bin_of(grid, p0)
        out = {} if b is None else {b: 1.0}
    return out


def virial(grid, pos, pairs, force, branch):
    """(nx, nz, 3, 3) Σ w f ⊗ branch, bin by bin."""
    out = np.zeros((grid.nx, grid.nz, 3, 3))
    for (a, _), f, br in zip(pairs, force, branch):
        for (i, j), w in segment_weights(grid, pos[a], pos[a] - br).items():
            out[i, j] += w * np.outer(f, br)
    return out


def bin_fields(grid, pos, vel, mass, snapshots=1):
    """dict of per-bin fields computed from the particles of each bin directly.

    Returns arrays: density, velocity, stress_kinetic, stress_kinetic_regression (about the
    least-squares fit v0 + L x of the bin: -sum m r r^T / V with the residuals r of numpy's
    lstsq), L_full, L_full_stderr, L_cw, L_cw_stderr (NaN where undefined: empty bins, < 5
    points for the full stderr...).
    """
    nx, nz = grid.shape
    vol = grid.bin_volume * snapshots
    res = {
        "count": np.zeros((nx, nz)),
        "density": np.zeros((nx, nz)),
        "velocity": np.full((nx, nz, 3), np.nan),
        "stress_kinetic": np.zeros((nx, nz, 3, 3)),
        "stress_kinetic_regression": np.zeros((nx, nz, 3, 3)),
        "L_full": np.full((nx, nz, 3, 3), np.nan),
        "L_full_stderr": np.full((nx, nz, 3, 3), np.nan),
        "L_cw": np.full((nx, nz, 3, 3), np.nan),
        "L_cw_stderr": np.full((nx, nz, 3, 3), np.nan),
    }
    for (i, j), idx in members(grid, pos).items():
        x, v, m = pos[idx], vel[idx], mass[idx]
        n = len(idx)
        res["count"][i, j] = n
        res["density"][i, j] = m.sum() / vol[i, j]
        vbar = (m[:, None] * v).sum(0) / m.sum()
        res["velocity"][i, j] = vbar
        dv = v - vbar
        res["stress_kinetic"][i, j] = -np.einsum("k,ka,kb->ab", m, dv, dv) / vol[i, j]
        res["stress_kinetic_regression"][i, j] = np.nan
        if n >= 4:
            X = np.c_[np.ones(n), x]
            coef, *_ = np.linalg.lstsq(X, v, rcond=None)
            res["L_full"][i, j] = coef[1:].T
            r = v - X @ coef
            res["stress_kinetic_regression"][i, j] = -np.einsum("k,ka,kb->ab", m, r, r) / vol[i, j]
            if n >= 5:
                resid = v - X @ coef
                s2 = (resid**2).sum(0) / (n - 4)
                cov = np.linalg.inv(X.T @ X)
                res["L_full_stderr"][i, j] = np.sqrt(s2[:, None] * np.diag(cov)[None, 1:])
            xh = x - x.mean(0)
            vh = v - v.mean(0)
            for a in range(3):
                for b in range(3):
                    sxx = (xh[:, b] ** 2).sum()
                    lab = (vh[:, a] * xh[:, b]).sum() / sxx
                    res["L_cw"][i, j, a, b] = lab
                    res["L_cw_stderr"][i, j, a, b] = math.sqrt(
                        ((vh[:, a] - lab * xh[:, b]) ** 2).sum() / ((n - 2) * sxx)
                    )
    return res
