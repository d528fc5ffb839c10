"""Numba kernels of the DEM step: velocity Verlet with a linear spring-dashpot contact law.

One step (``granflow.dem._simulate.Engine.step``)::

    drift:  v += dt/2 (f/m + g); w += dt/2 T/I; x += dt v     (per bead)
    [rebuild the neighbour list if a bead moved more than skin/2]
    pairs:  per neighbour entry (i, j): overlap, normal + tangential force, history;
            bead i's own row summed on the fly
    finish: per bead: add the entries where it is the second bead (fixed order), the drum
            and wall contacts,
            v += dt/2 (f/m + g); w += dt/2 T/I

Forces are evaluated with the half-step velocities (the usual DEM velocity Verlet, as in
LAMMPS's ``fix nve/sphere``). Each contact is computed once (half list) and written to its
own slot; the per-bead gather reads the slots in a fixed order, so results do not depend
on the number of threads.

Sign conventions (SCIENCE.md): for the pair (i, j), ``n = (x_j - x_i)/|x_j - x_i|``,
overlap ``delta = R_i + R_j - |x_j - x_i|``, contact-point velocity of j relative to i
``v_c = v_j - v_i + n x (R_i w_i + R_j w_j)``. The normal force on j is
``(kn delta - gamma_n v_c.n) n``; the tangential spring ``xi_t`` integrates ``-v_t`` and
the tangential force on j is ``kt xi_t - gamma_t v_t``, capped at ``mu |f_n|`` with the
spring rescaled to match the cap (consistent sliding). Stored per entry: ``fpair`` = the
force on i (``-(f_n n + f_t)``) and ``cpair = -(n x f_t)``, so that the torque on i is
``R_i cpair`` and on j ``R_j cpair``. A wall is body j with infinite mass, zero radius and
the velocity of its surface (the drum: ``Omega y x r``).

Contact flags (``touch``): 0 apart, 1 in contact, 2 the step in which a contact ended;
that step still carries the dashpot's share of the last step (``_separation_damping``), so
it is listed with the contacts of a snapshot, and the force per bead is exactly the sum of
the listed contact forces.

Model only what the scene needs: frictionless bead-bead contacts use a kernel with no
tangential terms; without friction anywhere there are no angular velocities at all; the
drum and wall terms and the gravity term are skipped when absent.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

TWO_SEVENTHS = 2.0 / 7.0


@njit(cache=True)
def _onset_weight(was, delta, vn, dt):
    """Weight of the dashpot in the first step of a contact.

    The dashpot force jumps from 0 to gamma v at the instant of contact, which falls
    anywhere inside a step: applied as a whole step it makes the restitution depend on
    that phase by ~|ln e| dt/tc. Weighting the first step's dashpot by ``s + 1/2``
    (``s``: the fraction of the step in contact, from the overlap and its rate) gives the
    impulse of the kick window exactly; :func:`_separation_damping` does the same at the
    end. Together they bring the restitution error at tc/dt = 50 from 1.4 % to 0.4 %.
    """
    if was == 1:
        return 1.0
    rate = -vn * dt
    if rate <= 0.0:
        return 1.0
    s = delta / rate
    if s > 1.0:
        s = 1.0
    return s + 0.5


@njit(cache=True)
def _separation_damping(delta, vn, gf, dt):
    """Mass-free normal force of the step in which a contact ended (overlap delta <= 0).

    The contact lasted a fraction ``u`` of the step; the dashpot force of the last
    contact step was applied for half a step beyond the step's midpoint only if u > 1/2:
    this term adds (or removes) the difference, ``-gamma vn (u - 1/2)``.
    """
    rate = vn * dt
    if rate <= 0.0:
        return 0.0
    u = (delta + rate) / rate
    if u < 0.0:
        u = 0.0
    if u > 1.0:
        u = 1.0
    return -gf * vn * (u - 0.5)


@njit(parallel=True, cache=True)
def drift(x, v, f, w, tq, inv_m, inv_i, g, dt, x_ref):
    """First half kick and drift. Returns the largest squared displacement since x_ref."""
    n = x.shape[0]
    h = 0.5 * dt
    rot = w.shape[0] == n
    disp = np.empty(n)
    for i in prange(n):
        im = inv_m[i]
        d2 = 0.0
        for a in range(3):
            va = v[i, a] + h * (f[i, a] * im + g[a])
            v[i, a] = va
            xa = x[i, a] + dt * va
            x[i, a] = xa
            dd = xa - x_ref[i, a]
            d2 += dd * dd
        disp[i] = d2
        if rot:
            ii = inv_i[i]
            for a in range(3):
                w[i, a] += h * tq[i, a] * ii
    return disp.max() if n > 0 else 0.0


@njit(parallel=True, fastmath=True, cache=True)
def pairs_frictionless(x, v, rad, mass, start, nbr, fpair, touch, period, coef, no_tension,
                       dt, f):
    """Normal forces only (bead-bead friction zero): no history, no torques.

    ``f[i]`` gets the sum over bead i's own row (the first-bead side); :func:`finish`
    adds the second-bead side and the walls.
    """
    n = x.shape[0]
    kf = coef[0]
    gf = coef[1]
    for i in prange(n):
        xi = x[i, 0]
        yi = x[i, 1]
        zi = x[i, 2]
        vxi = v[i, 0]
        vyi = v[i, 1]
        vzi = v[i, 2]
        ri = rad[i]
        mi = mass[i]
        sfx = 0.0
        sfy = 0.0
        sfz = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx = x[j, 0] - xi
            dy = x[j, 1] - yi
            dz = x[j, 2] - zi
            if period > 0.0:
                dy -= period * math.floor(dy / period + 0.5)
            rs = ri + rad[j]
            d2 = dx * dx + dy * dy + dz * dz
            was = touch[k]
            if d2 >= rs * rs and was != 1:
                touch[k] = 0
                fpair[k, 0] = 0.0
                fpair[k, 1] = 0.0
                fpair[k, 2] = 0.0
                continue
            d = math.sqrt(d2)
            inv = 1.0 / d
            nx = dx * inv
            ny = dy * inv
            nz = dz * inv
            mj = mass[j]
            meff = mi * mj / (mi + mj)
            vn = (v[j, 0] - vxi) * nx + (v[j, 1] - vyi) * ny + (v[j, 2] - vzi) * nz
            delta = rs - d
            if delta > 0.0:
                wd = _onset_weight(was, delta, vn, dt)
                fn = meff * (kf * delta - gf * vn * wd)
                touch[k] = 1
            else:
                fn = meff * _separation_damping(delta, vn, gf, dt)
                touch[k] = 2
            if no_tension and fn < 0.0:
                fn = 0.0
            fpair[k, 0] = -fn * nx
            fpair[k, 1] = -fn * ny
            fpair[k, 2] = -fn * nz
            sfx -= fn * nx
            sfy -= fn * ny
            sfz -= fn * nz
        f[i, 0] = sfx
        f[i, 1] = sfy
        f[i, 2] = sfz


@njit(parallel=True, fastmath=True, cache=True)
def pairs_frictional(x, v, w, rad, mass, start, nbr, hist, fpair, cpair, touch, period,
                     coef, no_tension, dt, f, tq):
    """Normal and tangential forces with spring history and the Coulomb cap.

    ``f[i]``, ``tq[i]`` get the sums over bead i's own row; :func:`finish` adds the rest.
    """
    n = x.shape[0]
    kf = coef[0]
    gf = coef[1]
    ktf = coef[2]
    gtf = coef[3]
    mu = coef[4]
    for i in prange(n):
        xi = x[i, 0]
        yi = x[i, 1]
        zi = x[i, 2]
        vxi = v[i, 0]
        vyi = v[i, 1]
        vzi = v[i, 2]
        ri = rad[i]
        mi = mass[i]
        wxi = ri * w[i, 0]
        wyi = ri * w[i, 1]
        wzi = ri * w[i, 2]
        sfx = 0.0
        sfy = 0.0
        sfz = 0.0
        scx = 0.0
        scy = 0.0
        scz = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx = x[j, 0] - xi
            dy = x[j, 1] - yi
            dz = x[j, 2] - zi
            if period > 0.0:
                dy -= period * math.floor(dy / period + 0.5)
            rj = rad[j]
            rs = ri + rj
            d2 = dx * dx + dy * dy + dz * dz
            was = touch[k]
            if d2 >= rs * rs:
                hist[k, 0] = 0.0
                hist[k, 1] = 0.0
                hist[k, 2] = 0.0
                cpair[k, 0] = 0.0
                cpair[k, 1] = 0.0
                cpair[k, 2] = 0.0
                fn = 0.0
                if was == 1:
                    # the step in which the contact ended: the dashpot's share
                    d = math.sqrt(d2)
                    inv = 1.0 / d
                    nx = dx * inv
                    ny = dy * inv
                    nz = dz * inv
                    mj = mass[j]
                    meff = mi * mj / (mi + mj)
                    sx = wxi + rj * w[j, 0]
                    sy = wyi + rj * w[j, 1]
                    sz = wzi + rj * w[j, 2]
                    vn = ((v[j, 0] - vxi + (ny * sz - nz * sy)) * nx
                          + (v[j, 1] - vyi + (nz * sx - nx * sz)) * ny
                          + (v[j, 2] - vzi + (nx * sy - ny * sx)) * nz)
                    fn = meff * _separation_damping(rs - d, vn, gf, dt)
                    if no_tension and fn < 0.0:
                        fn = 0.0
                    fpair[k, 0] = -fn * nx
                    fpair[k, 1] = -fn * ny
                    fpair[k, 2] = -fn * nz
                    sfx -= fn * nx
                    sfy -= fn * ny
                    sfz -= fn * nz
                    touch[k] = 2
                else:
                    touch[k] = 0
                    fpair[k, 0] = 0.0
                    fpair[k, 1] = 0.0
                    fpair[k, 2] = 0.0
                continue
            d = math.sqrt(d2)
            inv = 1.0 / d
            nx = dx * inv
            ny = dy * inv
            nz = dz * inv
            mj = mass[j]
            meff = mi * mj / (mi + mj)
            # R_i w_i + R_j w_j
            sx = wxi + rj * w[j, 0]
            sy = wyi + rj * w[j, 1]
            sz = wzi + rj * w[j, 2]
            # v_c = v_j - v_i + n x s
            vcx = v[j, 0] - vxi + (ny * sz - nz * sy)
            vcy = v[j, 1] - vyi + (nz * sx - nx * sz)
            vcz = v[j, 2] - vzi + (nx * sy - ny * sx)
            vn = vcx * nx + vcy * ny + vcz * nz
            delta = rs - d
            wd = _onset_weight(was, delta, vn, dt)
            fn = meff * (kf * delta - gf * vn * wd)
            if no_tension and fn < 0.0:
                fn = 0.0
            vtx = vcx - vn * nx
            vty = vcy - vn * ny
            vtz = vcz - vn * nz
            # spring: rotate onto the current tangent plane (keeping its length), integrate
            hx = hist[k, 0]
            hy = hist[k, 1]
            hz = hist[k, 2]
            h2 = hx * hx + hy * hy + hz * hz
            if h2 > 0.0:
                hn = hx * nx + hy * ny + hz * nz
                hx -= hn * nx
                hy -= hn * ny
                hz -= hn * nz
                p2 = hx * hx + hy * hy + hz * hz
                if p2 > 0.0:
                    sc = math.sqrt(h2 / p2)
                    hx *= sc
                    hy *= sc
                    hz *= sc
            hx -= vtx * dt
            hy -= vty * dt
            hz -= vtz * dt
            mt = TWO_SEVENTHS * meff
            gtw = gtf * wd
            ftx = mt * (ktf * hx - gtw * vtx)
            fty = mt * (ktf * hy - gtw * vty)
            ftz = mt * (ktf * hz - gtw * vtz)
            cap = mu * fn if fn > 0.0 else 0.0
            ft2 = ftx * ftx + fty * fty + ftz * ftz
            if ft2 > cap * cap:
                s = cap / math.sqrt(ft2)
                ftx *= s
                fty *= s
                ftz *= s
                # spring consistent with the capped force: ft = mt (kt h - gt vt)
                inv_k = 1.0 / (mt * ktf)
                hx = (ftx + mt * gtw * vtx) * inv_k
                hy = (fty + mt * gtw * vty) * inv_k
                hz = (ftz + mt * gtw * vtz) * inv_k
            hist[k, 0] = hx
            hist[k, 1] = hy
            hist[k, 2] = hz
            touch[k] = 1
            fix = -(fn * nx + ftx)
            fiy = -(fn * ny + fty)
            fiz = -(fn * nz + ftz)
            fpair[k, 0] = fix
            fpair[k, 1] = fiy
            fpair[k, 2] = fiz
            # cpair = -(n x ft)
            cx = -(ny * ftz - nz * fty)
            cy = -(nz * ftx - nx * ftz)
            cz = -(nx * fty - ny * ftx)
            cpair[k, 0] = cx
            cpair[k, 1] = cy
            cpair[k, 2] = cz
            sfx += fix
            sfy += fiy
            sfz += fiz
            scx += cx
            scy += cy
            scz += cz
        f[i, 0] = sfx
        f[i, 1] = sfy
        f[i, 2] = sfz
        tq[i, 0] = ri * scx
        tq[i, 1] = ri * scy
        tq[i, 2] = ri * scz


@njit(cache=True)
def _wall_contact(delta, nx, ny, nz, lever, vwx, vwy, vwz, vx, vy, vz, wx, wy, wz, m,
                  hist, ih, coef, rot, no_tension, dt, was):
    """Force on a bead by a wall (body j: infinite mass, surface velocity vw).

    Returns (fx, fy, fz, tx, ty, tz): force on the bead and torque about its centre.
    ``hist[ih]`` is the tangential spring of this bead-wall contact (when rot).
    """
    # v_c = v_w - v_i + R n x w_i
    sx = lever * wx
    sy = lever * wy
    sz = lever * wz
    vcx = vwx - vx + (ny * sz - nz * sy)
    vcy = vwy - vy + (nz * sx - nx * sz)
    vcz = vwz - vz + (nx * sy - ny * sx)
    # the wall's surface velocity and the spin are tangential by construction: leave them
    # out of the normal rate exactly (a smooth drum's speed then cannot act at all)
    vn = -(vx * nx + vy * ny + vz * nz)
    wd = 1.0
    if delta > 0.0:
        wd = _onset_weight(was, delta, vn, dt)
        fn = m * (coef[0] * delta - coef[1] * vn * wd)
    else:  # the step in which the contact ended
        fn = m * _separation_damping(delta, vn, coef[1], dt)
    if no_tension and fn < 0.0:
        fn = 0.0
    ftx = 0.0
    fty = 0.0
    ftz = 0.0
    if rot and delta > 0.0:
        vtx = vcx - vn * nx
        vty = vcy - vn * ny
        vtz = vcz - vn * nz
        hx = hist[ih, 0]
        hy = hist[ih, 1]
        hz = hist[ih, 2]
        h2 = hx * hx + hy * hy + hz * hz
        if h2 > 0.0:
            hn = hx * nx + hy * ny + hz * nz
            hx -= hn * nx
            hy -= hn * ny
            hz -= hn * nz
            p2 = hx * hx + hy * hy + hz * hz
            if p2 > 0.0:
                sc = math.sqrt(h2 / p2)
                hx *= sc
                hy *= sc
                hz *= sc
        hx -= vtx * dt
        hy -= vty * dt
        hz -= vtz * dt
        mt = TWO_SEVENTHS * m
        ktf = coef[2]
        gtf = coef[3] * wd
        ftx = mt * (ktf * hx - gtf * vtx)
        fty = mt * (ktf * hy - gtf * vty)
        ftz = mt * (ktf * hz - gtf * vtz)
        cap = coef[4] * fn if fn > 0.0 else 0.0
        ft2 = ftx * ftx + fty * fty + ftz * ftz
        if ft2 > cap * cap:
            s = cap / math.sqrt(ft2)
            ftx *= s
            fty *= s
            ftz *= s
            inv_k = 1.0 / (mt * ktf)
            hx = (ftx + mt * gtf * vtx) * inv_k
            hy = (fty + mt * gtf * vty) * inv_k
            hz = (ftz + mt * gtf * vtz) * inv_k
        hist[ih, 0] = hx
        hist[ih, 1] = hy
        hist[ih, 2] = hz
    fx = -(fn * nx + ftx)
    fy = -(fn * ny + fty)
    fz = -(fn * nz + ftz)
    # torque = (R n) x F = -R n x ft
    tx = -lever * (ny * ftz - nz * fty)
    ty = -lever * (nz * ftx - nx * ftz)
    tz = -lever * (nx * fty - ny * ftx)
    return fx, fy, fz, tx, ty, tz


@njit(parallel=True, cache=True)
def finish(x, v, w, f, tq, rad, mass, inv_m, inv_i, g, dt,
           start, fpair, cpair, tstart, tidx,
           drum_radius, omega, drum_coef, drum_hist, drum_touch, drum_force,
           wall_p, wall_n, wall_coef, wall_hist, wall_touch, wall_force,
           no_tension, kick):
    """Gather pair forces per bead (fixed order), add drum and flat-wall contacts, kick.

    ``drum_radius <= 0`` means no drum; ``wall_p.shape[0] == 0`` means no flat walls.
    ``w.shape[0] == 0`` means no rotations (frictionless scene). With ``kick`` False the
    forces are computed but the velocities left alone (the initial force evaluation).
    """
    n = x.shape[0]
    h = 0.5 * dt
    rot = w.shape[0] == n
    fric_pairs = cpair.shape[0] == fpair.shape[0]
    nwall = wall_p.shape[0]
    for i in prange(n):
        ri = rad[i]
        # own row: summed by the pair kernel; then the entries where i is the second bead
        fx = f[i, 0]
        fy = f[i, 1]
        fz = f[i, 2]
        tx = 0.0
        ty = 0.0
        tz = 0.0
        if rot and fric_pairs:
            cx = 0.0
            cy = 0.0
            cz = 0.0
            for q in range(tstart[i], tstart[i + 1]):
                k = tidx[q]
                fx -= fpair[k, 0]
                fy -= fpair[k, 1]
                fz -= fpair[k, 2]
                cx += cpair[k, 0]
                cy += cpair[k, 1]
                cz += cpair[k, 2]
            tx = tq[i, 0] + ri * cx
            ty = tq[i, 1] + ri * cy
            tz = tq[i, 2] + ri * cz
        else:
            for q in range(tstart[i], tstart[i + 1]):
                k = tidx[q]
                fx -= fpair[k, 0]
                fy -= fpair[k, 1]
                fz -= fpair[k, 2]
        xi = x[i, 0]
        yi = x[i, 1]
        zi = x[i, 2]
        wx = 0.0
        wy = 0.0
        wz = 0.0
        if rot:
            wx = w[i, 0]
            wy = w[i, 1]
            wz = w[i, 2]
        if drum_radius > 0.0:
            r = math.sqrt(xi * xi + zi * zi)
            delta = r + ri - drum_radius
            was = drum_touch[i]
            if (delta > 0.0 or was == 1) and r > 0.0:
                nx = xi / r
                nz = zi / r
                # contact point on the drum surface, its velocity Omega y x c = Omega (cz, 0, -cx)
                cx = drum_radius * nx
                cz = drum_radius * nz
                a, b, c, d, e, ff = _wall_contact(
                    delta, nx, 0.0, nz, ri, omega * cz, 0.0, -omega * cx,
                    v[i, 0], v[i, 1], v[i, 2], wx, wy, wz, mass[i],
                    drum_hist, i, drum_coef, rot, no_tension, dt, was)
                drum_touch[i] = 1 if delta > 0.0 else 2
                if delta <= 0.0 and rot:
                    drum_hist[i, 0] = 0.0
                    drum_hist[i, 1] = 0.0
                    drum_hist[i, 2] = 0.0
                drum_force[i, 0] = a
                drum_force[i, 1] = b
                drum_force[i, 2] = c
                fx += a
                fy += b
                fz += c
                tx += d
                ty += e
                tz += ff
            else:
                drum_touch[i] = 0
                if rot:
                    drum_hist[i, 0] = 0.0
                    drum_hist[i, 1] = 0.0
                    drum_hist[i, 2] = 0.0
        for wk in range(nwall):
            px = wall_p[wk, 0]
            py = wall_p[wk, 1]
            pz = wall_p[wk, 2]
            qx = wall_n[wk, 0]
            qy = wall_n[wk, 1]
            qz = wall_n[wk, 2]
            dist = (xi - px) * qx + (yi - py) * qy + (zi - pz) * qz
            delta = ri - dist
            slot = i * nwall + wk
            was = wall_touch[slot]
            if (delta > 0.0 or was == 1) and dist > 0.0:
                a, b, c, d, e, ff = _wall_contact(
                    delta, -qx, -qy, -qz, ri, 0.0, 0.0, 0.0,
                    v[i, 0], v[i, 1], v[i, 2], wx, wy, wz, mass[i],
                    wall_hist, slot, wall_coef[wk], rot, no_tension, dt, was)
                wall_touch[slot] = 1 if delta > 0.0 else 2
                if delta <= 0.0 and rot:
                    wall_hist[slot, 0] = 0.0
                    wall_hist[slot, 1] = 0.0
                    wall_hist[slot, 2] = 0.0
                wall_force[slot, 0] = a
                wall_force[slot, 1] = b
                wall_force[slot, 2] = c
                fx += a
                fy += b
                fz += c
                tx += d
                ty += e
                tz += ff
            else:
                wall_touch[slot] = 0
                if rot:
                    wall_hist[slot, 0] = 0.0
                    wall_hist[slot, 1] = 0.0
                    wall_hist[slot, 2] = 0.0
        f[i, 0] = fx
        f[i, 1] = fy
        f[i, 2] = fz
        if kick:
            im = inv_m[i]
            v[i, 0] += h * (fx * im + g[0])
            v[i, 1] += h * (fy * im + g[1])
            v[i, 2] += h * (fz * im + g[2])
        if rot:
            tq[i, 0] = tx
            tq[i, 1] = ty
            tq[i, 2] = tz
            if kick:
                ii = inv_i[i]
                w[i, 0] += h * tx * ii
                w[i, 1] += h * ty * ii
                w[i, 2] += h * tz * ii
