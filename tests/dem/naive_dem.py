"""Slow, plain-numpy reference of one DEM force evaluation (for the kernel tests).

Written from the formulas of docs/science.rst, vector by vector, without the kernels' algebra: for
each pair (i < j) and each bead-wall contact it returns the force and torque on every
bead and the updated tangential springs, given the half-step velocities (springs) and the
predicted end-of-step velocities (dashpots), as ``granflow.dem._kernels`` defines them.
"""

import numpy as np


def _onset(was, delta, vn, dt):
    if was == 1 or -vn * dt <= 0:
        return 1.0
    return min(delta / (-vn * dt), 1.0) + 0.5


def _separation(vn, vnp, delta, gn, dt):
    """Dashpot share of the step in which a contact ended (granflow's correction)."""
    if vn * dt <= 0:
        return 0.0
    u = min(max((delta + vn * dt) / (vn * dt), 0.0), 1.0)
    return -gn * vnp * (u - 0.5)


def _tangential(h, n, vt, vtp, kt, gt, mt, mu, fn, dt, wd):
    h = np.array(h, float)
    if h @ h > 0:
        p = h - (h @ n) * n
        if p @ p > 0:
            h = p * np.linalg.norm(h) / np.linalg.norm(p)
        else:
            h = p
    h = h - vt * dt
    ft = mt * (kt * h - gt * wd * vtp)
    cap = mu * max(fn, 0.0)
    if np.linalg.norm(ft) > cap:
        ft = ft * cap / np.linalg.norm(ft)
        h = (ft / mt + gt * wd * vtp) / kt
    return ft, h


def forces(
    x,
    v,
    w,
    vp,
    wp,
    rad,
    mass,
    pairs,
    hist,
    touch,
    coef,
    period,
    dt,
    drum=None,
    drum_hist=None,
    drum_touch=None,
):
    """Forces and torques on every bead; updated pair and drum springs.

    ``drum`` = (radius, omega, coef) or None.
    """
    n = len(x)
    f = np.zeros((n, 3))
    tq = np.zeros((n, 3))
    hist = np.array(hist, float)
    kn, gn, kt, gt, mu = coef
    for k, (i, j) in enumerate(pairs):
        d = x[j] - x[i]
        if period:
            d[1] -= period * np.round(d[1] / period)
        dist = np.linalg.norm(d)
        delta = rad[i] + rad[j] - dist
        nrm = d / dist
        if delta <= 0:
            hist[k] = 0
            if touch[k] == 1:  # ended in this step
                meff = mass[i] * mass[j] / (mass[i] + mass[j])
                vn = (v[j] - v[i]) @ nrm
                vnp = (vp[j] - vp[i]) @ nrm
                fj = meff * _separation(vn, vnp, delta, gn, dt) * nrm
                f[j] += fj
                f[i] -= fj
            continue
        meff = mass[i] * mass[j] / (mass[i] + mass[j])
        mt = 2 / 7 * meff

        def vcontact(vv, ww):
            # velocity of j's contact point relative to i's
            return (vv[j] + np.cross(ww[j], -rad[j] * nrm)) - (
                vv[i] + np.cross(ww[i], rad[i] * nrm)
            )

        vc, vcp = vcontact(v, w), vcontact(vp, wp)
        vn, vnp = vc @ nrm, vcp @ nrm
        wd = _onset(touch[k], delta, vn, dt)
        fn = meff * (kn * delta - gn * wd * vnp)
        ft, hist[k] = _tangential(
            hist[k], nrm, vc - vn * nrm, vcp - vnp * nrm, kt, gt, mt, mu, fn, dt, wd
        )
        fj = fn * nrm + ft  # force on j
        f[j] += fj
        f[i] -= fj
        tq[i] += np.cross(rad[i] * nrm, -fj)
        tq[j] += np.cross(-rad[j] * nrm, fj)
    if drum is not None:
        R, omega, dcoef = drum
        kn, gn, kt, gt, mu = dcoef
        drum_hist = np.array(drum_hist, float)
        for i in range(n):
            r = np.hypot(x[i, 0], x[i, 2])
            delta = r + rad[i] - R
            nrm = np.array([x[i, 0], 0, x[i, 2]]) / r  # bead -> wall
            if delta <= 0:
                drum_hist[i] = 0
                if drum_touch[i] == 1:
                    vn, vnp = -(v[i] @ nrm), -(vp[i] @ nrm)
                    f[i] -= mass[i] * _separation(vn, vnp, delta, gn, dt) * nrm
                continue
            c = R * nrm + np.array([0, x[i, 1], 0])
            vwall = np.cross([0, omega, 0], c)

            def vcontact(vv, ww):
                return vwall - (vv[i] + np.cross(ww[i], rad[i] * nrm))

            vc, vcp = vcontact(v, w), vcontact(vp, wp)
            vn, vnp = vc @ nrm, vcp @ nrm
            wd = _onset(drum_touch[i], delta, vn, dt)
            m = mass[i]
            fn = m * (kn * delta - gn * wd * vnp)
            ft, drum_hist[i] = _tangential(
                drum_hist[i], nrm, vc - vn * nrm, vcp - vnp * nrm, kt, gt, 2 / 7 * m, mu, fn, dt, wd
            )
            fb = -(fn * nrm + ft)
            f[i] += fb
            tq[i] += np.cross(rad[i] * nrm, fb)
    return f, tq, hist, drum_hist
