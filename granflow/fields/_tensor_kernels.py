"""Plain-array kernels for principal values, principal directions and coaxiality.

Everything here takes and returns NumPy arrays (float64, any leading shape) and trusts
its input; validation and labelling live in :mod:`granflow.fields._tensors`.

The in-plane (2 x 2) decompositions are closed forms, vectorised over the leading axes:
for a symmetric ``[[a, c], [c, b]]`` with mean ``m = (a + b)/2``, half-difference
``h = (a - b)/2`` and radius ``r = hypot(h, c)`` (Mohr's circle), the principal values are
``m + r >= m - r`` and the major direction makes the angle ``psi = atan2(c, h) / 2`` with
the first axis (towards the second axis), ``psi`` in (-90 deg, 90 deg]. No eigen-solver,
no iteration: exact, branch-free, and invariant to the scale of the tensor (``hypot`` and
``atan2`` neither overflow nor underflow between 1e-150 and 1e150).

The uniqueness ``|l1 - l2| / (|l1| + |l2|)`` is computed as ``r / max(|m|, r)``, the same
number without the cancellation of ``l1 - l2``. Directions are undefined (NaN) where it is
below the tolerance: repeated or near-repeated eigenvalues, the zero tensor, NaN input.

These are NumPy ufunc compositions rather than numba kernels on purpose: a closed form
on whole arrays runs at memory speed already, and ``np.linalg.eigh`` batches LAPACK over
the stack for the 3-D case, so there is nothing for a JIT to win and no compilation to wait
for.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "plane_parts",
    "plane_angle",
    "plane_principal",
    "plane_uniqueness",
    "fold_axes_angle",
    "coaxiality_angle",
    "signed_major_angle",
    "principal_3d",
    "compressibility",
    "skew_ratio",
    "alignment_cosine",
    "pair_by_direction",
]

HALF_PI = 0.5 * np.pi


def plane_parts(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean, half-difference and symmetrised off-diagonal of stacked 2 x 2 tensors.

    ``t`` has shape (..., 2, 2); returns ``m, h, c`` of shape (...). The antisymmetric
    part is discarded (it has no principal directions).
    """
    t = np.asarray(t, dtype=np.float64)
    a = t[..., 0, 0]
    b = t[..., 1, 1]
    c = 0.5 * (t[..., 0, 1] + t[..., 1, 0])
    return 0.5 * (a + b), 0.5 * (a - b), c


def plane_uniqueness(m: np.ndarray, h: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``|l1 - l2| / (|l1| + |l2|)`` of ``[[m + h, c], [c, m - h]]``; NaN for the zero tensor."""
    r = np.hypot(h, c)
    den = np.maximum(np.abs(m), r)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = r / den
    return np.where(den > 0, u, np.nan)


def plane_angle(t: np.ndarray, tol: float) -> np.ndarray:
    """Major-direction angle (radians, (-pi/2, pi/2]) only; NaN where uniqueness < tol."""
    m, h, c = plane_parts(t)
    r = np.hypot(h, c)
    den = np.maximum(np.abs(m), r)
    with np.errstate(invalid="ignore"):
        # uniqueness r/den >= tol without the division; False for 0/0 and NaN
        defined = (r >= tol * den) & (den > 0)
    psi = np.where(defined, 0.5 * np.arctan2(c, h), np.nan)
    return np.where(psi == -HALF_PI, HALF_PI, psi)


def plane_principal(
    t: np.ndarray, tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Principal values, directions, major-axis angle and uniqueness of 2 x 2 tensors.

    Parameters
    ----------
    t : (..., 2, 2) array
        Tensors in an orthonormal basis (e1, e2); symmetrised.
    tol : float
        Directions and the angle are NaN where the uniqueness is below ``tol``.

    Returns
    -------
    values : (..., 2)
        ``l1 >= l2``.
    directions : (..., 2, 2)
        ``directions[..., :, k]`` is the unit vector of value k: ``(cos psi, sin psi)``
        and ``(-sin psi, cos psi)`` (a right-handed pair, first component of the major
        direction >= 0).
    psi : (...)
        Angle of the major direction from e1 towards e2, radians, in (-pi/2, pi/2].
    uniqueness : (...)
    """
    m, h, c = plane_parts(t)
    r = np.hypot(h, c)
    values = np.stack([m + r, m - r], axis=-1)
    u = plane_uniqueness(m, h, c)
    with np.errstate(invalid="ignore"):
        defined = u >= tol  # False for NaN
    psi = np.where(defined, 0.5 * np.arctan2(c, h), np.nan)
    # arctan2 gives -pi for (c = -0.0, h < 0): the same axis as +pi/2, keep (-pi/2, pi/2]
    psi = np.where(psi == -HALF_PI, HALF_PI, psi)
    cp, sp = np.cos(psi), np.sin(psi)
    directions = np.empty(psi.shape + (2, 2))
    directions[..., 0, 0] = cp
    directions[..., 1, 0] = sp
    directions[..., 0, 1] = -sp
    directions[..., 1, 1] = cp
    return values, directions, psi, u


def fold_axes_angle(s: np.ndarray) -> np.ndarray:
    """Smallest angle between the axis pairs {s, s + pi/2} and {0, pi/2}: [0, pi/4] radians."""
    x = np.mod(np.abs(s), HALF_PI)
    return np.minimum(x, HALF_PI - x)


def _wrap_half_turn(s: np.ndarray) -> np.ndarray:
    """Wrap an angle between two lines (period pi) into (-pi/2, pi/2]."""
    w = np.mod(s + HALF_PI, np.pi) - HALF_PI  # [-pi/2, pi/2)
    return np.where(w == -HALF_PI, HALF_PI, w)


def signed_major_angle(t1: np.ndarray, t2: np.ndarray, tol: float) -> np.ndarray:
    """Angle from the major axis of ``t2`` to that of ``t1`` (radians, (-pi/2, pi/2]).

    Both (..., 2, 2); NaN where either has no unique principal directions.
    """
    return _wrap_half_turn(plane_angle(t1, tol) - plane_angle(t2, tol))


def coaxiality_angle(t1: np.ndarray, t2: np.ndarray, tol: float) -> np.ndarray:
    """Smallest angle between any principal direction of ``t1`` and any of ``t2``.

    Both (..., 2, 2); radians in [0, pi/4]; NaN where either has no unique directions.
    """
    return fold_axes_angle(signed_major_angle(t1, t2, tol))


def principal_3d(t: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Principal values (descending) and directions of stacked symmetric 3 x 3 tensors.

    Parameters
    ----------
    t : (..., 3, 3) array
        Symmetrised before decomposition.
    tol : float
        Direction k is NaN where value k is within ``tol * max|l|`` of another value
        (its eigenspace is not one-dimensional); all NaN for the zero tensor and for
        tensors with a non-finite entry.

    Returns
    -------
    values : (..., 3)
        ``l1 >= l2 >= l3``; NaN where the input has a non-finite entry.
    directions : (..., 3, 3)
        ``directions[..., :, k]`` is the unit eigenvector of ``l_k``, signed so that its
        largest-magnitude component is positive.
    """
    t = np.asarray(t, dtype=np.float64)
    sym = 0.5 * (t + np.swapaxes(t, -1, -2))
    finite = np.all(np.isfinite(sym), axis=(-2, -1))
    # scale each tensor to unit max-abs entry: LAPACK then sees O(1) numbers whatever
    # the units (1e-12 ... 1e12), and the scale is put back on the values exactly
    scale = np.max(np.abs(np.where(finite[..., None, None], sym, 0.0)), axis=(-2, -1))
    safe = np.where(finite & (scale > 0), scale, 1.0)
    work = np.where(finite[..., None, None], sym, 0.0) / safe[..., None, None]
    w, v = np.linalg.eigh(work)  # ascending
    w = w[..., ::-1]
    v = v[..., :, ::-1]
    # sign: largest-magnitude component positive
    idx = np.argmax(np.abs(v), axis=-2)  # (..., 3)
    lead = np.take_along_axis(v, idx[..., None, :], axis=-2)  # (..., 1, 3)
    v = v * np.where(lead < 0, -1.0, 1.0)
    spread = np.max(np.abs(w), axis=-1)  # (..., )
    gap_up = np.concatenate(
        [np.full(w.shape[:-1] + (1,), np.inf), w[..., :-1] - w[..., 1:]], axis=-1
    )
    gap_dn = np.concatenate(
        [w[..., :-1] - w[..., 1:], np.full(w.shape[:-1] + (1,), np.inf)], axis=-1
    )
    gap = np.minimum(gap_up, gap_dn)
    with np.errstate(invalid="ignore"):
        unique = (gap >= tol * spread[..., None]) & (spread[..., None] > 0) & finite[..., None]
    values = np.where(finite[..., None], w * safe[..., None], np.nan)
    directions = np.where(unique[..., None, :], v, np.nan)
    return values, directions


def compressibility(t: np.ndarray, tol: float) -> np.ndarray:
    """``|T_vol| / |T_dev|`` (Frobenius) of stacked 3 x 3 tensors.

    NaN where ``|T_dev| <= tol |T|`` (isotropic to within ``tol``: the ratio is dominated
    by rounding), for the zero tensor and for non-finite input.
    """
    t = np.asarray(t, dtype=np.float64)
    tr = np.trace(t, axis1=-2, axis2=-1)
    dev = t - (tr / 3.0)[..., None, None] * np.eye(3)
    nvol = np.abs(tr) / np.sqrt(3.0)
    # norms through a per-tensor scale so squares neither overflow nor underflow
    scale = np.max(np.abs(t), axis=(-2, -1))
    safe = np.where(scale > 0, scale, 1.0)
    ndev = np.sqrt(np.sum((dev / safe[..., None, None]) ** 2, axis=(-2, -1))) * safe
    ntot = np.sqrt(np.sum((t / safe[..., None, None]) ** 2, axis=(-2, -1))) * safe
    with np.errstate(invalid="ignore", divide="ignore"):
        out = nvol / ndev
        ok = ndev > tol * ntot
    return np.where(ok, out, np.nan)


def skew_ratio(t: np.ndarray) -> np.ndarray:
    """``|T - T^T| / (2 |T|)``: 0 for symmetric, 1 for antisymmetric; NaN for zero."""
    t = np.asarray(t, dtype=np.float64)
    scale = np.max(np.abs(t), axis=(-2, -1))
    safe = np.where(scale > 0, scale, 1.0)
    s = t / safe[..., None, None]
    skew = np.sqrt(np.sum((s - np.swapaxes(s, -1, -2)) ** 2, axis=(-2, -1)))
    full = np.sqrt(np.sum(s**2, axis=(-2, -1)))
    with np.errstate(invalid="ignore", divide="ignore"):
        out = skew / (2.0 * full)
    return np.where(full > 0, out, np.nan)


def alignment_cosine(t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
    """``t1 : t2 / (|t1| |t2|)`` of stacked square tensors (symmetric parts), in [-1, 1].

    1 for ``t1 = c t2`` with c > 0, -1 for c < 0, 0 for orthogonal tensors; NaN where
    either is zero or has a non-finite entry. Each tensor is scaled by its max-abs entry
    first, so the products neither overflow nor underflow.
    """
    out = []
    for t in (t1, t2):
        t = np.asarray(t, dtype=np.float64)
        t = 0.5 * (t + np.swapaxes(t, -1, -2))
        scale = np.max(np.abs(t), axis=(-2, -1))
        safe = np.where(scale > 0, scale, 1.0)  # NaN input stays NaN through the sums
        s = t / safe[..., None, None]
        out.append((s, np.sqrt(np.sum(s**2, axis=(-2, -1))), scale))
    (a, na, sa), (b, nb, sb) = out
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.sum(a * b, axis=(-2, -1)) / (na * nb)
    c = np.clip(c, -1.0, 1.0)  # round-off past +-1 for colinear tensors
    return np.where((sa > 0) & (sb > 0), c, np.nan)


def pair_by_direction(
    values1: np.ndarray, t1: np.ndarray, t2: np.ndarray, tol: float
) -> np.ndarray:
    """Reorder the in-plane principal values of ``t1`` to follow the directions of ``t2``.

    ``values1`` (..., 2) are ``t1``'s values, major first. Entry k of the result is the
    value of ``t1`` whose direction lies closer to direction k of ``t2``: swapped where the
    major axes are more than 45 deg apart (e.g. t1 = -t2), kept where either set of
    directions is undefined (equal values, nothing to pair).
    """
    s = signed_major_angle(t1, t2, tol)
    with np.errstate(invalid="ignore"):
        swap = np.abs(s) > 0.25 * np.pi  # False for NaN
    return np.where(swap[..., None], values1[..., ::-1], values1)
