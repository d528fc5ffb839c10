"""Direct least-squares ellipse fit and the global dynamic angle of repose (thesis §7.3.1).

Fitzgibbon, Pilu & Fisher (1999) fit the conic ``A x² + B xz + C z² + D x + E z + F = 0``
minimising the algebraic distance ``Σ (aᵀ d_i)²`` under the ellipse constraint
``4AC - B² = 1``: a generalised eigenproblem with exactly one admissible (elliptic)
solution. Halir & Flusser (1998) split the design matrix into its quadratic and linear
parts, eliminate the linear part exactly (``a2 = -S3⁻¹ S2ᵀ a1``) and solve a 3 × 3 ordinary
eigenproblem, avoiding the singular scatter matrix of the original: the numerically stable
form used here. The points are first centred and scaled to unit RMS radius (the fit is
then invariant to the units), and the conic is mapped back.

The dynamic angle of repose of Govender et al. (2016) is the angle of the fitted ellipse's
semi-major axis with the horizontal, the ellipse being fitted to the equilibrium surface
(:func:`dynamic_repose`).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from granflow.errors import FeatureError

__all__ = ["fit_ellipse", "dynamic_repose", "conic_to_ellipse"]


def _halir_flusser(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    D1 = np.stack([x * x, x * z, z * z], axis=1)
    D2 = np.stack([x, z, np.ones_like(x)], axis=1)
    S1, S2, S3 = D1.T @ D1, D1.T @ D2, D2.T @ D2
    if np.linalg.cond(S3) > 1e13:
        raise FeatureError(
            "fit_ellipse: the points are collinear (the linear scatter matrix "
            "is singular); an ellipse needs points spread in two directions"
        )
    T = -np.linalg.solve(S3, S2.T)
    M = S1 + S2 @ T
    # premultiply by the inverse of the constraint matrix C1 = [[0,0,2],[0,-1,0],[2,0,0]]
    M = np.stack([M[2] / 2.0, -M[1], M[0] / 2.0])
    w, V = np.linalg.eig(M)
    V = np.real(V)
    cond = 4.0 * V[0] * V[2] - V[1] ** 2
    ok = np.flatnonzero(cond > 0)
    if ok.size == 0:
        raise FeatureError(
            "fit_ellipse: no elliptic solution (the best conic through the "
            "points is a hyperbola or parabola: the points are not elliptical "
            "or too nearly collinear)"
        )
    a1 = V[:, ok[np.argmin(np.abs(np.real(w[ok])))]]
    return np.concatenate([a1, T @ a1])


def conic_to_ellipse(coef) -> tuple[float, float, float, float, float]:
    """Centre, semi-axes and angle of the ellipse ``A x² + B xz + C z² + D x + E z + F = 0``.

    Returns (centre_x, centre_z, semi_major, semi_minor, angle in degrees of the semi-major
    axis from the x axis, in (-90, 90]). Raises FeatureError for a non-ellipse.
    """
    A, B, C, D, E, F = (float(c) for c in coef)
    if A + C < 0:  # make the quadratic part positive definite for an ellipse
        A, B, C, D, E, F = -A, -B, -C, -D, -E, -F
    Q = np.array([[A, B / 2], [B / 2, C]])
    det = np.linalg.det(Q)
    if not det > 0:
        raise FeatureError("fit_ellipse: the fitted conic is not an ellipse (4AC - B² <= 0)")
    c = np.linalg.solve(2 * Q, [-D, -E])
    Fc = F + 0.5 * (D * c[0] + E * c[1])
    w, V = np.linalg.eigh(Q)  # ascending: the smaller eigenvalue is the major axis
    if Fc * w[0] >= 0:
        raise FeatureError("fit_ellipse: the fitted conic is an imaginary ellipse")
    semi = np.sqrt(-Fc / w)
    major = V[:, 0]
    ang = np.degrees(np.arctan2(major[1], major[0]))
    if ang <= -90:
        ang += 180
    elif ang > 90:
        ang -= 180
    if semi[0] - semi[1] <= 1e-9 * semi[0]:
        ang = np.nan  # a circle has no major axis
    return float(c[0]), float(c[1]), float(semi[0]), float(semi[1]), float(ang)


def _distance_to_ellipse(x, z, cx, cz, a, b, angle):
    """Geometric distance of points to an ellipse: dense sampling, then Newton in the angle."""
    ca, sa = np.cos(np.radians(angle)), np.sin(np.radians(angle))
    # points in the ellipse's frame
    u = (x - cx) * ca + (z - cz) * sa
    w = -(x - cx) * sa + (z - cz) * ca
    th = np.linspace(0, 2 * np.pi, 512, endpoint=False)
    d2 = (a * np.cos(th)[None] - u[:, None]) ** 2 + (b * np.sin(th)[None] - w[:, None]) ** 2
    t = th[np.argmin(d2, axis=1)]
    for _ in range(8):  # Newton on f(t) = d/dt |E(t) - p|^2 / 2
        c, s = np.cos(t), np.sin(t)
        f = (a * c - u) * (-a * s) + (b * s - w) * (b * c)
        fp = a * a * s * s - (a * c - u) * a * c + b * b * c * c - (b * s - w) * b * s
        t = t - np.where(np.abs(fp) > 1e-300, f / np.where(fp == 0, 1, fp), 0.0)
    return np.hypot(a * np.cos(t) - u, b * np.sin(t) - w)


def fit_ellipse(x, z, *, collinear_tol: float = 1e-6) -> xr.Dataset:
    """Fit an ellipse to points by Fitzgibbon's direct least squares (Halir & Flusser form).

    Parameters
    ----------
    x, z : array-like or xarray.DataArray
        Coordinates of the points (m). Non-finite pairs are left out.
    collinear_tol : float
        The points are refused as (near-)collinear when the smaller singular value of their
        centred coordinates is below ``collinear_tol`` times the larger one.

    Returns
    -------
    xarray.Dataset
        Scalars ``center_x``, ``center_z``, ``semi_major``, ``semi_minor`` (m), ``angle``
        (degree, of the semi-major axis from the horizontal, in (-90, 90]; NaN for a
        circle), ``rms_distance``
        (m, RMS geometric distance of the points to the ellipse, sampled), ``n``; attrs
        ``coefficients`` (A..F of the conic in the input units).

    Raises
    ------
    FeatureError
        Fewer than 5 points, (near-)collinear points, no elliptic solution.

    Examples
    --------
    >>> t = np.linspace(0, np.pi, 20)
    >>> e = fit_ellipse(3 * np.cos(t), 1 + 2 * np.sin(t))
    >>> round(float(e.semi_major), 9), round(float(e.center_z), 9)
    (3.0, 1.0)
    """
    x = np.asarray(getattr(x, "values", x), dtype=float).ravel()
    z = np.asarray(getattr(z, "values", z), dtype=float).ravel()
    if x.shape != z.shape:
        raise FeatureError(f"fit_ellipse: x and z differ in length ({x.size} and {z.size})")
    ok = np.isfinite(x) & np.isfinite(z)
    x, z = x[ok], z[ok]
    if x.size < 5:
        raise FeatureError(
            f"fit_ellipse: need at least 5 finite points to fit an ellipse, received {x.size}"
        )
    mx, mz = x.mean(), z.mean()
    xc, zc = x - mx, z - mz
    sv = np.linalg.svd(np.stack([xc, zc], axis=1), compute_uv=False)
    if sv[0] == 0 or sv[1] < collinear_tol * sv[0]:
        raise FeatureError(
            f"fit_ellipse: the {x.size} points are (nearly) collinear (singular-value ratio "
            f"{(sv[1] / sv[0]) if sv[0] else 0.0:.3g} < collinear_tol = {collinear_tol:g}); "
            "an ellipse is undefined"
        )
    scale = np.sqrt(np.mean(xc**2 + zc**2))
    u, w = xc / scale, zc / scale
    a = _halir_flusser(u, w)
    A, B, C, D, E, F = a
    # back to the original units: u = (x - mx)/s, w = (z - mz)/s
    s = scale
    A2, B2, C2 = A / s**2, B / s**2, C / s**2
    D2 = D / s - 2 * A2 * mx - B2 * mz
    E2 = E / s - 2 * C2 * mz - B2 * mx
    F2 = F + A2 * mx**2 + B2 * mx * mz + C2 * mz**2 - D / s * mx - E / s * mz
    coef = np.array([A2, B2, C2, D2, E2, F2])
    # geometry from the normalised conic, then mapped back: exact to round-off even for a
    # small ellipse far from the origin, where the conic in input units cancels badly
    ux, uz, a_, b_, ang = conic_to_ellipse(a)
    cx, cz, a_, b_ = mx + s * ux, mz + s * uz, s * a_, s * b_
    # RMS geometric distance, by dense sampling of the ellipse
    dmin = _distance_to_ellipse(x, z, cx, cz, a_, b_, ang)
    out = xr.Dataset(
        {
            "center_x": ((), cx, {"units": "m", "long_name": "ellipse centre x"}),
            "center_z": ((), cz, {"units": "m", "long_name": "ellipse centre z"}),
            "semi_major": ((), a_, {"units": "m", "long_name": "semi-major axis"}),
            "semi_minor": ((), b_, {"units": "m", "long_name": "semi-minor axis"}),
            "angle": (
                (),
                ang,
                {
                    "units": "degree",
                    "long_name": "angle of the semi-major axis from the horizontal",
                },
            ),
            "rms_distance": (
                (),
                float(np.sqrt(np.mean(dmin**2))),
                {"units": "m", "long_name": "RMS distance of the points"},
            ),
            "n": ((), int(x.size), {"units": "1", "long_name": "points fitted"}),
        }
    )
    out.attrs.update(
        feature="ellipse",
        method="Halir & Flusser (1998) direct least squares",
        coefficients=coef.tolist(),
    )
    return out


def dynamic_repose(equilibrium: xr.Dataset, **kwargs) -> xr.Dataset:
    """Global dynamic angle of repose: the ellipse fitted to the equilibrium surface.

    Parameters
    ----------
    equilibrium : xarray.Dataset
        An equilibrium surface (:func:`granflow.features.equilibrium_surface`), or any Dataset
        of points with ``x`` and ``z``.
    **kwargs
        Passed to :func:`fit_ellipse`.

    Returns
    -------
    xarray.Dataset
        The ellipse of :func:`fit_ellipse` plus ``repose`` (degree): the magnitude of the
        semi-major axis's angle from the horizontal (the drum's sense of rotation only sets
        the sign of ``angle``).
    """
    e = fit_ellipse(equilibrium["x"], equilibrium["z"], **kwargs)
    e["repose"] = (
        (),
        abs(float(e["angle"])),
        {"units": "degree", "long_name": "dynamic angle of repose"},
    )
    e.attrs["feature"] = "dynamic_repose"
    return e
