"""Numba kernel of the field algebra of :mod:`granflow.fields._derive`, one pass per bin.

:func:`derive_bins` computes, from the moments of B bins (plain arrays, flattened to
``(B, ...)``) and the regression gradient of :func:`granflow.fields._kernels.regression_bins`,
every field that :func:`granflow.fields._derive._fields_numpy` (the numpy reference, kept
for the tests) and the tensor kernels of :mod:`granflow.fields._tensor_kernels` compute:
density, packing fraction, velocity, kinetic and contact stress, stress, pressure, shear
stress, friction, strain rate, divergence, shear rate, inertial number, coaxiality and
alignment. Same formulas, same NaN rules, the operations in the same order where numpy's
are defined (the 9-term sums in numpy's pairwise order); the values agree with the
numpy definitions to round-off (a few ulp: ``np.einsum``'s summation order is not
specified), and the kernel is deterministic (no threads, no reductions across bins).

On 10 frames of 55 x 40 bins the numpy algebra costs ~20 ms (a hundred array passes
over small arrays, each a few microseconds of overhead plus a temporary); the kernel
does the same in one pass at ~1/10 of it.

The kernel trusts its input: absent moments are zero-length arrays with their flag
False, absent outputs zero-length arrays (never written).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

HALF_PI = 0.5 * math.pi
RAD_TO_DEG = 180.0 / math.pi


@njit(cache=True, nogil=True)
def _sum9(a):
    """Sum of the 9 entries of a 3 x 3 array in numpy's pairwise order (8 partial sums,
    then the ninth term): the order ``np.sum(t, axis=(-2, -1))`` uses on a contiguous
    stack."""
    r0 = a[0, 0]
    r1 = a[0, 1]
    r2 = a[0, 2]
    r3 = a[1, 0]
    r4 = a[1, 1]
    r5 = a[1, 2]
    r6 = a[2, 0]
    r7 = a[2, 1]
    return ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7)) + a[2, 2]


@njit(cache=True, nogil=True)
def _npmod(a, b):
    """``np.mod(a, b)`` for floats: fmod, moved into the sign of b, +0.0 for a zero."""
    m = np.fmod(a, b)
    if m != 0.0:
        if (b < 0.0) != (m < 0.0):
            m += b
    else:
        m = math.copysign(0.0, b)
    return m


@njit(cache=True, nogil=True)
def _plane_angle(a, b, c_lo, c_hi, tol):
    """Major-axis angle of ``[[a, c], [c, b]]``, c = (c_lo + c_hi)/2, in (-pi/2, pi/2];
    NaN where its uniqueness is below ``tol`` (as ``_tensor_kernels.plane_angle``)."""
    c = 0.5 * (c_lo + c_hi)
    m = 0.5 * (a + b)
    h = 0.5 * (a - b)
    r = math.hypot(h, c)
    am = abs(m)
    if am != am or r != r:
        return np.nan
    den = am if am > r else r
    if not (r >= tol * den and den > 0.0):
        return np.nan
    psi = 0.5 * math.atan2(c, h)
    if psi == -HALF_PI:
        psi = HALF_PI
    return psi


@njit(cache=True, nogil=True)
def _coaxiality_deg(tau, dd, tol):
    """Angle (degrees, [0, 45]) between the in-plane (x, z) principal axes of tau and D."""
    p1 = _plane_angle(tau[0, 0], tau[2, 2], tau[0, 2], tau[2, 0], tol)
    p2 = _plane_angle(dd[0, 0], dd[2, 2], dd[0, 2], dd[2, 0], tol)
    s = p1 - p2
    if s != s:
        return np.nan
    w = _npmod(s + HALF_PI, math.pi) - HALF_PI
    if w == -HALF_PI:
        w = HALF_PI
    x = _npmod(abs(w), HALF_PI)
    y = HALF_PI - x
    return (x if x < y else y) * RAD_TO_DEG


@njit(cache=True, nogil=True)
def _scaled_sym(t, out):
    """Symmetric part of ``t`` scaled by its max-abs entry into ``out``; returns the
    scale (NaN when an entry is NaN)."""
    scale = 0.0
    bad = False
    for i in range(3):
        for j in range(3):
            v = 0.5 * (t[i, j] + t[j, i])
            out[i, j] = v
            av = abs(v)
            if av != av:
                bad = True
            elif av > scale:
                scale = av
    if bad:
        scale = np.nan
    safe = scale if scale > 0.0 else 1.0
    for i in range(3):
        for j in range(3):
            out[i, j] = out[i, j] / safe
    return scale


@njit(cache=True, nogil=True)
def _alignment(tau, dd, a, b, prod):
    """``tau : D / (|tau| |D|)`` of the symmetric parts, clipped to [-1, 1]; NaN where
    either is zero or not finite (as ``_tensor_kernels.alignment_cosine``)."""
    sa = _scaled_sym(tau, a)
    sb = _scaled_sym(dd, b)
    if not (sa > 0.0 and sb > 0.0):
        return np.nan
    for i in range(3):
        for j in range(3):
            prod[i, j] = a[i, j] * a[i, j]
    na = math.sqrt(_sum9(prod))
    for i in range(3):
        for j in range(3):
            prod[i, j] = b[i, j] * b[i, j]
    nb = math.sqrt(_sum9(prod))
    for i in range(3):
        for j in range(3):
            prod[i, j] = a[i, j] * b[i, j]
    c = _sum9(prod) / (na * nb)
    if c > 1.0:
        c = 1.0
    elif c < -1.0:
        c = -1.0
    return c


@njit(cache=True, nogil=True)
def derive_bins(
    count,
    vol,
    mass,
    volume,
    momentum,
    momentum_flux,
    virial,
    s1,
    s2,
    u1,
    cvx,
    lg,
    has_mass,
    has_volume,
    kinetic,
    has_virial,
    regress,
    kinetic_regression,
    full_shear,
    inertial,
    d,
    rho_p,
    tensors,
    tol,
    o_density,
    o_packing,
    o_velocity,
    o_kinetic,
    o_contact,
    o_stress,
    o_pressure,
    o_tau,
    o_friction,
    o_strain,
    o_divergence,
    o_shear_rate,
    o_inertial,
    o_coaxiality,
    o_alignment,
):
    """All fields of B bins, one bin at a time (see the module notes).

    Inputs (B,) ``count``, ``vol`` (the effective volume T V_bin), ``mass``, ``volume``;
    (B, 3) ``momentum``, ``s1`` (Σx̂), ``u1`` (Σv); (B, 3, 3) ``momentum_flux``,
    ``virial``, ``s2``, ``cvx``, ``lg`` (the regression gradient, NaN where undefined).
    Flags say which inputs exist (``kinetic``: mass, momentum and flux; ``regress``: the
    regression moments and ``lg``) and which options apply; the outputs of the fields
    that exist are overwritten.
    """
    nan = np.nan
    stress_on = has_virial and kinetic
    flux = np.empty((3, 3))
    sk = np.empty((3, 3))
    s = np.empty((3, 3))
    tau = np.empty((3, 3))
    dd = np.empty((3, 3))
    sq = np.empty((3, 3))
    sxx = np.empty((3, 3))
    svx = np.empty((3, 3))
    lz = np.empty((3, 3))
    lsx = np.empty((3, 3))
    w1 = np.empty((3, 3))
    w2 = np.empty((3, 3))
    dead = np.empty(3, dtype=np.bool_)
    sqrt2 = math.sqrt(2.0)
    for b in range(count.shape[0]):
        v = vol[b]
        if has_mass:
            o_density[b] = mass[b] / v
        if has_volume:
            o_packing[b] = volume[b] / v
        shear_rate = nan
        if regress:
            for i in range(3):
                for j in range(3):
                    dd[i, j] = 0.5 * (lg[b, i, j] + lg[b, j, i])
                    o_strain[b, i, j] = dd[i, j]
            o_divergence[b] = dd[0, 0] + dd[1, 1] + dd[2, 2]
            if full_shear:
                for i in range(3):
                    for j in range(3):
                        sq[i, j] = dd[i, j] ** 2
                norm = math.sqrt(_sum9(sq))
            else:
                norm = math.sqrt(dd[0, 0] ** 2 + dd[2, 2] ** 2 + dd[0, 2] ** 2 + dd[2, 0] ** 2)
            shear_rate = sqrt2 * norm
            o_shear_rate[b] = shear_rate
        if kinetic:
            m = mass[b]
            pm = m if m > 0.0 else nan
            for i in range(3):
                o_velocity[b, i] = momentum[b, i] / pm
            for i in range(3):
                for j in range(3):
                    mean = momentum[b, i] * momentum[b, j] / pm if m > 0.0 else 0.0
                    flux[i, j] = momentum_flux[b, i, j] - mean
            if kinetic_regression:
                # G = L S_vx^T + S_vx L^T - L S_xx L^T (mean_shear_flux), weighted by the
                # mean bead mass; an empty bin keeps zero flux
                n = count[b]
                nn = n if n > 0.0 else nan
                allnan = True
                for i in range(3):
                    for j in range(3):
                        sxx[i, j] = s2[b, i, j] - s1[b, i] * s1[b, j] / nn
                        svx[i, j] = cvx[b, i, j] - u1[b, i] * s1[b, j] / nn
                        if lg[b, i, j] == lg[b, i, j]:
                            allnan = False
                for j in range(3):
                    col = True
                    for i in range(3):
                        if lg[b, i, j] == lg[b, i, j]:
                            col = False
                    dead[j] = col and not allnan
                for i in range(3):
                    for j in range(3):
                        lz[i, j] = 0.0 if dead[j] else lg[b, i, j]
                        if dead[j]:
                            svx[i, j] = 0.0
                        if dead[i] or dead[j]:
                            sxx[i, j] = 0.0
                for i in range(3):
                    for j in range(3):
                        acc = 0.0
                        for k in range(3):
                            acc += lz[i, k] * svx[j, k]
                        lsx[i, j] = acc
                for i in range(3):
                    for j in range(3):
                        acc = 0.0
                        for k in range(3):
                            for l in range(3):
                                acc += lz[i, k] * sxx[k, l] * lz[j, l]
                        g = lsx[i, j] + lsx[j, i] - acc
                        if m > 0.0:
                            flux[i, j] = flux[i, j] - (m / nn) * g
            for i in range(3):
                for j in range(3):
                    sk[i, j] = -flux[i, j] / v
                    o_kinetic[b, i, j] = sk[i, j]
        if has_virial:
            for i in range(3):
                for j in range(3):
                    sc = -virial[b, i, j] / v
                    o_contact[b, i, j] = sc
                    if stress_on:
                        s[i, j] = sk[i, j] + sc
                        o_stress[b, i, j] = s[i, j]
        if stress_on:
            p = -(s[0, 0] + s[1, 1] + s[2, 2]) / 3.0
            o_pressure[b] = p
            for i in range(3):
                for j in range(3):
                    tau[i, j] = s[i, j] + p if i == j else s[i, j] + p * 0.0
                    o_tau[b, i, j] = tau[i, j]
                    sq[i, j] = tau[i, j] ** 2
            pp = p if p > 0.0 else nan
            o_friction[b] = math.sqrt(_sum9(sq) / 2.0) / pp
            if inertial:
                o_inertial[b] = shear_rate * d * math.sqrt(rho_p / pp)
            if tensors:
                o_coaxiality[b] = _coaxiality_deg(tau, dd, tol)
                o_alignment[b] = _alignment(tau, dd, w1, w2, sq)
