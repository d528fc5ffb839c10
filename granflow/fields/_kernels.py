"""Numba kernels of the bin moments: plain arrays in, accumulated sums out.

The public wrappers in :mod:`granflow.fields._moments` validate shapes and dtypes; these
kernels trust their input. Every kernel *adds* into the output arrays it is given, so the
same arrays can accumulate several frames (pooling is a plain sum).

Geometry
--------
A bin is the infinite prism ``[x0, x1] x R x [z0, z1]`` (it spans the periodic length).

*Sphere ∩ bin.* With the ball of radius r centred at the origin, let ``cap(h)`` be the
volume of the ball beyond the plane at signed distance h, and ``wedge(a, b)`` the volume
of the ball in the quarter space ``{x > a, z > b}``. Inclusion-exclusion over the four
half spaces outside the bin (two opposite ones never intersect) gives::

    V = 4/3 pi r^3 - sum_faces cap(h_f) + sum_edges wedge(h_f, h_g)

For ``a, b >= 0`` and ``a^2 + b^2 < r^2`` the wedge integrates in closed form
(integrate the chord ``2 sqrt(r^2 - x^2 - z^2)`` over z, then by parts over x)::

    wedge(a, b) = 2/3 r^3 atan2(r c, a b) - g(a) atan2(c, b) - g(b) atan2(c, a) + 2/3 a b c
    c = sqrt(r^2 - a^2 - b^2),   g(t) = r^2 t - t^3 / 3

(b = 0 gives half a cap, a = b = 0 a quarter ball), and reflections extend it to any
signs: ``wedge(-a, b) = cap(b) - wedge(a, b)``.

*Segment ∩ bin.* Liang-Barsky clipping of the segment ``p0 + t (p1 - p0)``, t in [0, 1],
against the x and z slabs of the bin gives the parameter interval inside it; its length
is the weight w. For a segment parallel to a slab the slab is taken half open
``[lo, hi)`` so that a segment lying on an edge counts once. Interval ends at a shared
edge are computed by the same floating-point operations from both sides, so the weights
of a segment telescope: they sum to 1 up to the rounding of one subtraction per bin.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

FOUR_THIRDS_PI = 4.0 * math.pi / 3.0


@njit(cache=True, nogil=True)
def uniform_inverse_spacing(edges):
    """1 / spacing when the edges are uniform (to 1e-12 relative), else 0."""
    n = edges.size - 1
    h = (edges[n] - edges[0]) / n
    for i in range(n):
        if abs(edges[i + 1] - edges[i] - h) > 1e-12 * abs(h):
            return 0.0
    return 1.0 / h


@njit(cache=True, nogil=True)
def locate(edges, x, inv_h=0.0):
    """Bin index i with ``edges[i] <= x < edges[i+1]``; -1 below (or NaN), n above.

    With ``inv_h > 0`` (uniform edges) the index is computed in O(1) and then corrected
    against the edges themselves, so both paths give exactly the same half-open bins.
    """
    n = edges.size - 1
    if not (x >= edges[0]):
        return -1
    if x >= edges[n]:
        return n
    if inv_h > 0.0:
        i = int((x - edges[0]) * inv_h)
        if i > n - 1:
            i = n - 1
        while i > 0 and x < edges[i]:
            i -= 1
        while i < n - 1 and x >= edges[i + 1]:
            i += 1
        return i
    lo = 0
    hi = n
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if edges[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True, nogil=True)
def cap_volume(r, h):
    """Volume of a ball of radius r beyond a plane at signed distance h from its centre."""
    if h >= r:
        return 0.0
    if h <= -r:
        return FOUR_THIRDS_PI * r * r * r
    d = r - h
    return math.pi * d * d * (2.0 * r + h) / 3.0


@njit(cache=True, nogil=True)
def _wedge_positive(r, a, b):
    # ball of radius r at the origin ∩ {x > a, z > b}, with a, b >= 0
    c2 = r * r - a * a - b * b
    if c2 <= 0.0:
        return 0.0
    c = math.sqrt(c2)
    ga = r * r * a - a * a * a / 3.0
    gb = r * r * b - b * b * b / 3.0
    v = (
        2.0 / 3.0 * r * r * r * math.atan2(r * c, a * b)
        - ga * math.atan2(c, b)
        - gb * math.atan2(c, a)
        + 2.0 / 3.0 * a * b * c
    )
    return v if v > 0.0 else 0.0


@njit(cache=True, nogil=True)
def wedge_volume(r, a, b):
    """Volume of a ball of radius r (centre at the origin) in ``{x > a, z > b}``."""
    if a >= r or b >= r:
        return 0.0
    if a < 0.0:
        if b < 0.0:
            # {x > a, z > b} = ball - {x < a} - {z < b} + {x < a, z < b}
            return (
                FOUR_THIRDS_PI * r * r * r
                - cap_volume(r, -a)
                - cap_volume(r, -b)
                + _wedge_positive(r, -a, -b)
            )
        return cap_volume(r, b) - _wedge_positive(r, -a, b)
    if b < 0.0:
        return cap_volume(r, a) - _wedge_positive(r, a, -b)
    return _wedge_positive(r, a, b)


@njit(cache=True, nogil=True)
def sphere_prism_volume(r, cx, cz, x0, x1, z0, z1):
    """Volume of the ball (radius r, centre (cx, ., cz)) inside ``[x0, x1] x R x [z0, z1]``."""
    ax0 = cx - x0  # distance from the centre to the plane x = x0, region x < x0 beyond
    ax1 = x1 - cx
    bz0 = cz - z0
    bz1 = z1 - cz
    if ax0 <= -r or ax1 <= -r or bz0 <= -r or bz1 <= -r:
        return 0.0  # the ball is entirely outside one slab
    if ax0 >= r and ax1 >= r and bz0 >= r and bz1 >= r:
        return FOUR_THIRDS_PI * r * r * r
    v = (
        FOUR_THIRDS_PI * r * r * r
        - cap_volume(r, ax0)
        - cap_volume(r, ax1)
        - cap_volume(r, bz0)
        - cap_volume(r, bz1)
        + wedge_volume(r, ax0, bz0)
        + wedge_volume(r, ax0, bz1)
        + wedge_volume(r, ax1, bz0)
        + wedge_volume(r, ax1, bz1)
    )
    return v if v > 0.0 else 0.0


@njit(cache=True, nogil=True)
def _wedge_given(r, a, b, w):
    """:func:`wedge_volume` given ``w = _wedge_positive(r, |a|, |b|)`` (unused when the
    quarter space misses the ball's slab, ``a >= r`` or ``b >= r``)."""
    if a >= r or b >= r:
        return 0.0
    if a < 0.0:
        if b < 0.0:
            return FOUR_THIRDS_PI * r * r * r - cap_volume(r, -a) - cap_volume(r, -b) + w
        return cap_volume(r, b) - w
    if b < 0.0:
        return cap_volume(r, a) - w
    return w


@njit(cache=True, nogil=True)
def _clamp(i, n):
    if i < 0:
        return 0
    if i > n - 1:
        return n - 1
    return i


#: columns of the per-bin record of :func:`particle_moments` (one row of 46 float64 per
#: bin, so a bead's sums land in 6 adjacent cache lines instead of 9 arrays)
P_MASS = 0
P_POSITION = 1  # 3
P_POSITION_POSITION = 4  # 9, row-major (a, b)
P_VELOCITY = 13  # 3
P_MOMENTUM = 16  # 3
P_VELOCITY_POSITION = 19  # 9
P_VELOCITY_VELOCITY = 28  # 9
P_MOMENTUM_FLUX = 37  # 9
P_COLUMNS = 46


@njit(cache=True, nogil=True)
def _add3(acc, row, c, a0, a1, a2):
    # acc[row, c:c+3] += (a0, a1, a2), indexed in place: a row view (acc[row]) would cost
    # a reference count increment and decrement per bead, two locked (fencing) atomics
    acc[row, c] += a0
    acc[row, c + 1] += a1
    acc[row, c + 2] += a2


@njit(cache=True, nogil=True)
def _add_outer(acc, row, c, a0, a1, a2, b0, b1, b2):
    # acc[row, c + 3 a + b] += a_a b_b, row-major
    _add3(acc, row, c, a0 * b0, a0 * b1, a0 * b2)
    _add3(acc, row, c + 3, a1 * b0, a1 * b1, a1 * b2)
    _add3(acc, row, c + 6, a2 * b0, a2 * b1, a2 * b2)


@njit(cache=True, nogil=True)
def _add_upper(acc, row, c, a0, a1, a2):
    # the upper triangle (b >= a) of _add_outer(acc, row, c, a, a)
    _add3(acc, row, c, a0 * a0, a0 * a1, a0 * a2)
    acc[row, c + 4] += a1 * a1
    acc[row, c + 5] += a1 * a2
    acc[row, c + 8] += a2 * a2


@njit(cache=True, nogil=True)
def particle_moments(xe, ze, y_centre, period, pos, vel, mass, has_vel, has_mass, count, acc):
    """Accumulate the per-bin particle sums of one frame (see ``MOMENT_DIMS``).

    ``count`` (nx, nz) int64; ``acc`` (nx * nz, P_COLUMNS) float64, bin (i, j) in row
    ``i * nz + j``, the sums in the columns ``P_*`` (mass and momenta only with
    ``has_mass``, velocity sums only with ``has_vel``). Coordinates enter relative to the
    bin centre (x, z) and to ``y_centre`` (y, wrapped into [-period/2, period/2) when
    ``period > 0``). One record per bin rather than one array per moment: 30 % less time
    on 65 863 beads in random order, the same operations in the same order.

    Σx̂x̂ᵀ and Σvvᵀ are accumulated in their upper triangles and mirrored once at the end
    (the products commute exactly), so ``acc`` must hold symmetric blocks there on entry:
    zeros, or this kernel's earlier output.
    """
    nx = xe.size - 1
    nz = ze.size - 1
    hx = uniform_inverse_spacing(xe)
    hz = uniform_inverse_spacing(ze)
    for k in range(pos.shape[0]):
        ix = locate(xe, pos[k, 0], hx)
        iz = locate(ze, pos[k, 2], hz)
        if ix < 0 or ix >= nx or iz < 0 or iz >= nz:
            continue
        # scalars, not a scratch array: the stores into acc cannot alias them, so they
        # stay in registers instead of being reloaded after every store
        x0 = pos[k, 0] - 0.5 * (xe[ix] + xe[ix + 1])
        x1 = pos[k, 1] - y_centre
        if period > 0.0:
            x1 -= period * math.floor(x1 / period + 0.5)
        x2 = pos[k, 2] - 0.5 * (ze[iz] + ze[iz + 1])
        count[ix, iz] += 1
        row = ix * nz + iz
        _add3(acc, row, P_POSITION, x0, x1, x2)
        # upper triangle only: x_a x_b == x_b x_a in IEEE arithmetic, so the lower
        # triangle is copied from it after the loop (sums in the same bead order)
        _add_upper(acc, row, P_POSITION_POSITION, x0, x1, x2)
        if has_mass:
            acc[row, P_MASS] += mass[k]
        if has_vel:
            v0 = vel[k, 0]
            v1 = vel[k, 1]
            v2 = vel[k, 2]
            _add3(acc, row, P_VELOCITY, v0, v1, v2)
            _add_outer(acc, row, P_VELOCITY_POSITION, v0, v1, v2, x0, x1, x2)
            _add_upper(acc, row, P_VELOCITY_VELOCITY, v0, v1, v2)
            if has_mass:
                mk = mass[k]
                m0 = mk * v0
                m1 = mk * v1
                m2 = mk * v2
                _add3(acc, row, P_MOMENTUM, m0, m1, m2)
                # all nine: (m v_a) v_b and (m v_b) v_a differ in the last bit
                _add_outer(acc, row, P_MOMENTUM_FLUX, m0, m1, m2, v0, v1, v2)
    _mirror(acc, P_POSITION_POSITION)
    if has_vel:
        _mirror(acc, P_VELOCITY_VELOCITY)


@njit(cache=True, nogil=True)
def _mirror(acc, c):
    # lower triangle of the 3x3 block at column c := its upper triangle, every bin
    for r in range(acc.shape[0]):
        for a in range(1, 3):
            for b in range(a):
                acc[r, c + 3 * a + b] = acc[r, c + 3 * b + a]


@njit(cache=True, nogil=True)
def volume_moments(xe, ze, pos, radius, out):
    """Add ``V(sphere ∩ bin)`` of every sphere to every bin it overlaps (m3)."""
    nx = xe.size - 1
    nz = ze.size - 1
    hx = uniform_inverse_spacing(xe)
    hz = uniform_inverse_spacing(ze)
    for k in range(pos.shape[0]):
        r = radius[k]
        cx = pos[k, 0]
        cz = pos[k, 2]
        if not (r > 0.0):
            continue
        i0 = locate(xe, cx - r, hx)
        i1 = locate(xe, cx + r, hx)
        j0 = locate(ze, cz - r, hz)
        j1 = locate(ze, cz + r, hz)
        if i1 < 0 or i0 >= nx or j1 < 0 or j0 >= nz:
            continue  # entirely outside the grid (or NaN)
        i0 = _clamp(i0, nx)
        i1 = _clamp(i1, nx)
        j0 = _clamp(j0, nz)
        j1 = _clamp(j1, nz)
        if (
            i0 == i1
            and j0 == j1
            and cx - r >= xe[i0]
            and cx + r <= xe[i0 + 1]
            and cz - r >= ze[j0]
            and cz + r <= ze[j0 + 1]
        ):
            out[i0, j0] += FOUR_THIRDS_PI * r * r * r
            continue
        # The wedges of a bin are non-zero only at a corner whose x and z edges both cut
        # the sphere (|distance| < r); with bins wider than the bead there is at most one
        # such corner, shared by the four bins around it, and every bin's wedge_volume
        # there uses the same _wedge_positive(r, |a|, |b|) (negating a distance is exact):
        # computed once, the volumes are bit for bit those of sphere_prism_volume.
        ex = -1
        nex = 0
        for e in range(i0, i1 + 2):
            if abs(cx - xe[e]) < r:
                ex = e
                nex += 1
        ez = -1
        nez = 0
        for e in range(j0, j1 + 2):
            if abs(cz - ze[e]) < r:
                ez = e
                nez += 1
        if nex > 1 or nez > 1:  # bins narrower than the bead: every corner on its own
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    out[i, j] += sphere_prism_volume(r, cx, cz, xe[i], xe[i + 1], ze[j], ze[j + 1])
            continue
        w = 0.0
        if nex == 1 and nez == 1:
            w = _wedge_positive(r, abs(cx - xe[ex]), abs(cz - ze[ez]))
        # In a bin that the sphere reaches, each of its faces is either beyond the sphere
        # (distance >= r: cap and wedges exactly 0.0) or the one cutting edge, so of the
        # four caps and four wedges of sphere_prism_volume only the x cap, the z cap and
        # the wedge between them can be non-zero; adding or subtracting the exact zeros
        # changes nothing, so ((ball - cap_x) - cap_z) + wedge is its value bit for bit.
        ball = FOUR_THIRDS_PI * r * r * r
        for i in range(i0, i1 + 1):
            ax0 = cx - xe[i]
            ax1 = xe[i + 1] - cx
            if ax0 <= -r or ax1 <= -r:
                continue  # the sphere does not reach this column of bins
            cut_x = True
            if ax0 < r:
                ax = ax0
            elif ax1 < r:
                ax = ax1
            else:
                cut_x = False
                ax = r
            cap_x = cap_volume(r, ax) if cut_x else 0.0
            for j in range(j0, j1 + 1):
                bz0 = cz - ze[j]
                bz1 = ze[j + 1] - cz
                if bz0 <= -r or bz1 <= -r:
                    continue
                v = ball
                if cut_x:
                    v -= cap_x
                if bz0 < r:
                    v -= cap_volume(r, bz0)
                    if cut_x:
                        v += _wedge_given(r, ax, bz0, w)
                elif bz1 < r:
                    v -= cap_volume(r, bz1)
                    if cut_x:
                        v += _wedge_given(r, ax, bz1, w)
                if v > 0.0:
                    out[i, j] += v


@njit(cache=True, nogil=True)
def clip_fraction(px, pz, dx, dz, x0, x1, z0, z1):
    """Fraction of the segment ``(px, pz) + t (dx, dz)``, t in [0, 1], inside the
    rectangle ``[x0, x1] x [z0, z1]`` (Liang-Barsky); 0 when it misses."""
    t0 = 0.0
    t1 = 1.0
    # x slab
    if dx == 0.0:
        if px < x0 or px >= x1:
            return 0.0
    else:
        ta = (x0 - px) / dx
        tb = (x1 - px) / dx
        if dx < 0.0:
            ta, tb = tb, ta
        if ta > t0:
            t0 = ta
        if tb < t1:
            t1 = tb
    # z slab
    if dz == 0.0:
        if pz < z0 or pz >= z1:
            return 0.0
    else:
        ta = (z0 - pz) / dz
        tb = (z1 - pz) / dz
        if dz < 0.0:
            ta, tb = tb, ta
        if ta > t0:
            t0 = ta
        if tb < t1:
            t1 = tb
    if t1 > t0:
        return t1 - t0
    return 0.0


@njit(cache=True, nogil=True)
def _slab_times(edges, e0, e1, p, d, t):
    """``t[e - e0] = (edges[e] - p) / d`` for e in e0..e1: each edge's crossing parameter
    once, shared by the two bins on either side (the same division clip_fraction does)."""
    for e in range(e0, e1 + 1):
        t[e - e0] = (edges[e] - p) / d


@njit(cache=True, nogil=True, inline="always")
def _slab_clip(t, k, d, t0, t1):
    """``(t0, t1)`` narrowed to the slab whose edges the segment crosses at ``t[k]`` and
    ``t[k + 1]`` (:func:`_slab_times`; direction ``d != 0``): the Liang-Barsky step of
    :func:`clip_fraction`, comparisons only."""
    ta = t[k]
    tb = t[k + 1]
    if d < 0.0:
        ta, tb = tb, ta
    if ta > t0:
        t0 = ta
    if tb < t1:
        t1 = tb
    return t0, t1


@njit(cache=True, nogil=True)
def _add_outer33(o, a0, a1, a2, b0, b1, b2):
    # o[a, b] += a_a b_b for a (3, 3) block
    o[0, 0] += a0 * b0
    o[0, 1] += a0 * b1
    o[0, 2] += a0 * b2
    o[1, 0] += a1 * b0
    o[1, 1] += a1 * b1
    o[1, 2] += a1 * b2
    o[2, 0] += a2 * b0
    o[2, 1] += a2 * b1
    o[2, 2] += a2 * b2


@njit(cache=True, nogil=True)
def virial_moments(xe, ze, pos, first, force, branch, out):
    """Add ``w f ⊗ branch`` of every contact to every bin its segment crosses (N m).

    The segment runs from ``pos[first[k]]`` to ``pos[first[k]] - branch[k]`` in (x, z);
    ``out[i, j, a, b] += w * force[k, a] * branch[k, b]``, w as :func:`clip_fraction`
    computes it, bit for bit, the contacts added in order.
    """
    nx = xe.size - 1
    nz = ze.size - 1
    hx = uniform_inverse_spacing(xe)
    hz = uniform_inverse_spacing(ze)
    tx = np.empty(nx + 1)
    tz = np.empty(nz + 1)
    prev = -1
    px = 0.0
    pz = 0.0
    ip = -1
    jp = -1
    for k in range(first.size):
        p = first[k]
        if p != prev:
            # contacts come grouped by their first bead (the H5MD order): locate it once
            prev = p
            px = pos[p, 0]
            pz = pos[p, 2]
            ip = locate(xe, px, hx)
            jp = locate(ze, pz, hz)
        # the contact's components in scalars: the stores into out cannot alias them
        f0 = force[k, 0]
        f1 = force[k, 1]
        f2 = force[k, 2]
        b0 = branch[k, 0]
        b1 = branch[k, 1]
        b2 = branch[k, 2]
        dx = -b0
        dz = -b2
        qx = px + dx
        qz = pz + dz
        if (
            0 <= ip < nx
            and 0 <= jp < nz
            and xe[ip] <= qx < xe[ip + 1]
            and ze[jp] <= qz < ze[jp + 1]
        ):
            # both ends in one bin (the common case): the whole segment is inside, w = 1
            # (a bin is convex); the half-open rule applies to the ends as for any point
            _add_outer33(out[ip, jp], f0, f1, f2, b0, b1, b2)
            continue
        # locate is monotone, so the bins of min(px, qx) and max(px, qx) are the min and
        # max of the ends' bins: one more locate per axis instead of four
        iq = locate(xe, qx, hx)
        jq = locate(ze, qz, hz)
        i0 = min(ip, iq)
        i1 = max(ip, iq)
        j0 = min(jp, jq)
        j1 = max(jp, jq)
        if i1 < 0 or i0 >= nx or j1 < 0 or j0 >= nz:
            continue
        i0 = _clamp(i0, nx)
        i1 = _clamp(i1, nx)
        j0 = _clamp(j0, nz)
        j1 = _clamp(j1, nz)
        # clip_fraction of each bin, with the slab parameters of each edge computed once
        if dx != 0.0:
            _slab_times(xe, i0, i1 + 1, px, dx, tx)
        if dz != 0.0:
            _slab_times(ze, j0, j1 + 1, pz, dz, tz)
        for i in range(i0, i1 + 1):
            xa = 0.0
            xb = 1.0
            if dx == 0.0:
                if px < xe[i] or px >= xe[i + 1]:
                    continue
            else:
                xa, xb = _slab_clip(tx, i - i0, dx, xa, xb)
            for j in range(j0, j1 + 1):
                t0 = xa
                t1 = xb
                if dz == 0.0:
                    if pz < ze[j] or pz >= ze[j + 1]:
                        continue
                else:
                    t0, t1 = _slab_clip(tz, j - j0, dz, t0, t1)
                if t1 > t0:
                    w = t1 - t0
                    _add_outer33(out[i, j], w * f0, w * f1, w * f2, b0, b1, b2)


@njit(cache=True, nogil=True)
def _inverse3(a, out):
    """Inverse of a 3x3 matrix by the adjugate into ``out``; returns the determinant."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]
    c02 = a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]
    c10 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c11 = a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]
    c12 = a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]
    c20 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    c21 = a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]
    c22 = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    det = a[0, 0] * c00 + a[0, 1] * c10 + a[0, 2] * c20
    if det != 0.0:
        inv = 1.0 / det
        out[0, 0] = c00 * inv
        out[0, 1] = c01 * inv
        out[0, 2] = c02 * inv
        out[1, 0] = c10 * inv
        out[1, 1] = c11 * inv
        out[1, 2] = c12 * inv
        out[2, 0] = c20 * inv
        out[2, 1] = c21 * inv
        out[2, 2] = c22 * inv
    return det


@njit(cache=True, nogil=True)
def regression_bins(n, s1, s2, u1, cvx, qvv, full, min_count, var_tol, det_tol, lg, se):
    """Velocity gradient and standard error of B bins from their regression moments.

    ``n`` (B,), ``s1`` (B, 3) = Σx̂, ``s2`` (B, 3, 3) = Σx̂x̂ᵀ, ``u1`` (B, 3) = Σv,
    ``cvx`` (B, 3, 3) = Σ v_i x̂_j, ``qvv`` (B, 3, 3) = Σ v vᵀ; ``lg``, ``se`` (B, 3, 3) are
    overwritten (NaN where undefined). ``full``: multivariate least squares on the axes
    with spread (an axis without spread is dropped: NaN column); else the nine 1-D
    regressions. See granflow.fields._derive for the formulas.
    """
    nan = np.nan
    sxx = np.empty((3, 3))
    svx = np.empty((3, 3))
    red = np.empty((3, 3))
    inv = np.empty((3, 3))
    svv = np.empty(3)
    live = np.empty(3, dtype=np.bool_)
    for b in range(n.shape[0]):
        nb = n[b]
        for i in range(3):
            for j in range(3):
                lg[b, i, j] = nan
                se[b, i, j] = nan
        if nb < min_count or nb < 2.0:
            continue
        for i in range(3):
            svv[i] = qvv[b, i, i] - u1[b, i] * u1[b, i] / nb
            for j in range(3):
                sxx[i, j] = s2[b, i, j] - s1[b, i] * s1[b, j] / nb
                svx[i, j] = cvx[b, i, j] - u1[b, i] * s1[b, j] / nb
        nlive = 0
        scale = 0.0
        for j in range(3):
            live[j] = sxx[j, j] > var_tol * s2[b, j, j] and sxx[j, j] > 0.0
            if live[j]:
                nlive += 1
                scale += sxx[j, j]
        if nlive == 0:
            continue
        if full:
            scale /= nlive
            if nb < nlive + 1.0:
                continue
            for i in range(3):
                for j in range(3):
                    if live[i] and live[j]:
                        red[i, j] = sxx[i, j]
                    elif i == j:
                        red[i, j] = scale
                    else:
                        red[i, j] = 0.0
            det = _inverse3(red, inv)
            if not (det > det_tol * scale * scale * scale):
                continue
            dof = nb - 1.0 - nlive
            for i in range(3):
                rss = svv[i]
                li = np.zeros(3)
                for j in range(3):
                    acc = 0.0
                    for k in range(3):
                        if live[k]:
                            acc += svx[i, k] * inv[k, j]
                    li[j] = acc
                    if live[j]:
                        rss -= acc * svx[i, j]
                if rss < 0.0:
                    rss = 0.0
                for j in range(3):
                    if live[j]:
                        lg[b, i, j] = li[j]
                        if dof > 0.0:
                            se[b, i, j] = math.sqrt(rss / dof * inv[j, j])
        else:
            for j in range(3):
                if not live[j]:
                    continue
                for i in range(3):
                    l_ij = svx[i, j] / sxx[j, j]
                    lg[b, i, j] = l_ij
                    if nb > 2.0:
                        rss = svv[i] - l_ij * svx[i, j]
                        if rss < 0.0:
                            rss = 0.0
                        se[b, i, j] = math.sqrt(rss / ((nb - 2.0) * sxx[j, j]))
