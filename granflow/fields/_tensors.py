r"""Labelled tensors: principal values and directions, coaxiality, colinearity.

The constitutive law of Jop et al. (2006), :math:`\tau = \sqrt2\,\mu(I)\,p\,D/|D|`, assumes
that the shear stress :math:`\tau` and the strain rate :math:`D` are *colinear* (:doc:`/science`,
the reference's §6.3-6.4). The reference splits that into

1. **coaxiality** -- the principal directions of :math:`\tau` and :math:`D` in the plane of
   rotation (x, z) coincide. Its measure :math:`\theta` is the smallest angle between any
   principal direction of one and any of the other, in [0°, 45°] (Figure 6.3).
   :func:`major_axis_angle` is the signed angle between the major axes, in (-90°, 90°].
2. **equal scaling** of the in-plane principal values: :math:`\zeta_1/\delta_1 = \zeta_2/\delta_2`
   (:func:`colinearity`), each value of τ paired with the value of D whose principal
   direction is closer to its own.

θ has no sign: it is folded into [0°, 45°], so τ = -2D (stress *opposing* the strain rate)
has θ = 0, and major axes 80-90° apart count as nearly coaxial. The reference's θ is kept as
it is, for comparison; the sense is given by :func:`alignment`, the cosine
:math:`\tau:D/(|\tau||D|)` (1 for τ = cD with c > 0, -1 for c < 0), and by the directed
:func:`major_axis_angle` ψ (coaxial in the law's sense: ψ near 0, not near ±90°). For
in-plane pure shears the alignment is cos 2ψ.

θ means something only where both tensors have distinct in-plane principal values; the
reference checks that with the *uniqueness* :math:`\zeta_\Delta = |\zeta_1 - \zeta_2| /
(|\zeta_1| + |\zeta_2|)` and :math:`\delta_\Delta` (eqs 6.8-6.9, :func:`uniqueness`). Here the
directions, θ and the angles are NaN wherever a uniqueness is below ``tol`` (default
1e-6, a numerical guard against repeated eigenvalues; raise it, e.g. to 0.05, for a physical
cut), for the zero tensor and for NaN input -- never an arbitrary angle.

Incompressibility is reported by :func:`compressibility`, :math:`|D_{vol}|/|D_{dev}|`.
Every function that takes :math:`D` accepts ``deviatoric=True`` to use
:math:`D_{dev} = D - \mathrm{tr}(D) I/3` instead (the reference's appendix B, after Rycroft et
al. 2009). θ and the angles are *identical* either way -- adding a multiple of the identity
does not move principal directions -- while :math:`\delta_\Delta` and the colinearity ratios
change.

Conventions: tensors are DataArrays with dims (..., "i", "j") and coords
``i = j = ["x", "y", "z"]`` (at least "x" and "z" for the in-plane measures). Inputs are
symmetrised, :math:`(T + T^T)/2`: the antisymmetric part has no principal directions, and a
binned stress is symmetric only up to sampling noise (:func:`principal` reports the
discarded part as ``asymmetry``). Principal values are sorted descending, tension (and
extension) positive: :math:`\lambda_1` is the most tensile. In-plane angles are measured
from +x towards +z. All functions work lazily on dask-backed arrays.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import xarray as xr

from . import _tensor_kernels as _k

__all__ = [
    "principal",
    "coaxiality",
    "major_axis_angle",
    "uniqueness",
    "colinearity",
    "compressibility",
    "alignment",
    "tensor_measures",
]

DEFAULT_TOL = 1e-6
_PLANE = ("x", "z")
_AXES3 = ("x", "y", "z")
_GUFUNC_KW = {"allow_rechunk": True}


# ----------------------------------------------------------------------------- checks
def _check_tensor(t, name: str, func: str, labels=_PLANE) -> None:
    fix = (
        "Fix: pass a tensor variable such as ds['shear_stress'] or ds['strain_rate'] "
        "(dims (..., 'i', 'j'), coords i = j = ['x', 'y', 'z'])."
    )
    if not isinstance(t, xr.DataArray):
        raise TypeError(
            f"{func}: {name} must be an xarray.DataArray with dims (..., 'i', 'j'); "
            f"got {type(t).__name__}. {fix}"
        )
    missing = [d for d in ("i", "j") if d not in t.dims]
    if missing:
        raise ValueError(
            f"{func}: {name} must have tensor dims 'i' and 'j'; got dims {tuple(t.dims)} "
            f"(missing {missing}). {fix}"
        )
    for d in ("i", "j"):
        if d not in t.coords:
            raise ValueError(
                f"{func}: {name} has dim {d!r} without coordinate labels; expected "
                f"{d} = {list(_AXES3)}. Fix: {name}.assign_coords({d}=['x', 'y', 'z'])."
            )
        have = [str(v) for v in t.coords[d].values]
        lack = [lab for lab in labels if lab not in have]
        if lack:
            raise ValueError(
                f"{func}: {name} coordinate {d!r} must contain {list(labels)}; got {have} "
                f"(missing {lack}). {fix}"
            )
        if len(set(have)) != len(have):
            raise ValueError(f"{func}: {name} coordinate {d!r} has repeated labels {have}.")


def _check_tol(tol: float, func: str) -> float:
    tol = float(tol)
    if not (0.0 <= tol < 1.0):
        raise ValueError(
            f"{func}: tol is a relative tolerance in [0, 1); got {tol}. "
            f"Fix: use e.g. tol=1e-6 (numerical guard) or tol=0.05 (physical cut)."
        )
    return tol


def _units(t: xr.DataArray) -> str:
    return str(t.attrs.get("units", ""))


def _ratio_units(num: str, den: str) -> str:
    if not num and not den:
        return "1"
    if den == "s-1":
        return f"{num} s".strip()
    if num == den:
        return "1"
    return f"{num or '1'} / ({den or '1'})"


def _plane(t: xr.DataArray) -> xr.DataArray:
    """The (x, z) block, ordered x then z, as float64."""
    return t.sel(i=list(_PLANE), j=list(_PLANE)).astype(np.float64)


def _full(t: xr.DataArray) -> xr.DataArray:
    return t.sel(i=list(_AXES3), j=list(_AXES3)).astype(np.float64)


def _deviator(t: xr.DataArray, func: str, name: str) -> xr.DataArray:
    """``T - tr(T) I / 3`` with the 3-D trace (needs i = j = x, y, z)."""
    _check_tensor(t, name, func, labels=_AXES3)
    full = _full(t)
    tr = sum(full.sel(i=a, j=a, drop=True) for a in _AXES3)
    eye = xr.DataArray(np.eye(3), dims=("i", "j"), coords={"i": list(_AXES3), "j": list(_AXES3)})
    out = full - tr * eye / 3.0
    out.attrs = dict(t.attrs)
    return out.transpose(*t.dims)


def _maybe_dev(t, deviatoric: bool, func: str, name: str) -> xr.DataArray:
    return _deviator(t, func, name) if deviatoric else t


def _ufunc(kernel, *args, core, out_core, sizes=None, n_out=1, **kw):
    gk = dict(_GUFUNC_KW)
    if sizes:
        gk["output_sizes"] = sizes
    return xr.apply_ufunc(
        kernel,
        *args,
        input_core_dims=core,
        output_core_dims=out_core,
        dask="parallelized",
        output_dtypes=[np.float64] * n_out,
        dask_gufunc_kwargs=gk,
        kwargs=kw,
    )


def _strip_ij(t: xr.DataArray) -> xr.DataArray:
    """Drop scalar coordinates i/j left over from selections."""
    return t.drop_vars([c for c in ("i", "j") if c in t.coords and c not in t.dims])


# ----------------------------------------------------------------------------- public
def principal(
    tensor: xr.DataArray,
    plane: Literal["xz"] | None = "xz",
    *,
    tol: float = DEFAULT_TOL,
) -> xr.Dataset:
    r"""Principal values and directions of a (..., i, j) tensor.

    Parameters
    ----------
    tensor : xarray.DataArray
        Dims (..., "i", "j"), coords ``i = j = ["x", "y", "z"]``; e.g. ``ds["stress"]``
        [Pa] or ``ds["strain_rate"]`` [s-1]. Symmetrised, :math:`(T + T^T)/2`, first.
    plane : "xz" or None
        "xz" (default): decompose the (x, z) block, the plane of rotation (closed form).
        None: the full 3-D tensor (LAPACK ``eigh``, batched).
    tol : float
        Relative tolerance for repeated eigenvalues. In the plane a direction is NaN where
        the uniqueness :math:`|\lambda_1-\lambda_2|/(|\lambda_1|+|\lambda_2|)` < ``tol``; in
        3-D direction k is NaN where :math:`\lambda_k` is within ``tol * max|λ|`` of
        another value.

    Returns
    -------
    xarray.Dataset
        ``value`` (..., k) [tensor units], sorted :math:`\lambda_1 \ge \lambda_2 (\ge
        \lambda_3)` on ``k = [1, 2(, 3)]`` (tension/extension positive: k = 1 is the most
        tensile); ``direction`` (..., i, k) [1], unit eigenvectors, ``i = ["x", "z"]`` in
        the plane (a right-handed pair with the x component of k = 1 non-negative) or
        ``["x", "y", "z"]`` in 3-D (largest-magnitude component positive);
        ``asymmetry`` (...) [1], :math:`|T - T^T|/(2|T|)`, the discarded part. In the plane
        also ``angle`` (...) [degree], direction 1 from +x towards +z in (-90, 90], and
        ``uniqueness`` (...) [1].

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> T = xr.DataArray(np.diag([2.0, 0.0, -2.0]), dims=("i", "j"),
    ...                  coords={"i": ["x", "y", "z"], "j": ["x", "y", "z"]})
    >>> principal(T)["value"].values.tolist()
    [2.0, -2.0]
    >>> float(principal(T)["angle"])
    0.0
    """
    func = "principal"
    tol = _check_tol(tol, func)
    if plane not in ("xz", None):
        raise ValueError(
            f"{func}: plane must be 'xz' (the plane of rotation) or None (3-D); got {plane!r}."
        )
    labels = _PLANE if plane == "xz" else _AXES3
    _check_tensor(tensor, "tensor", func, labels=labels)
    units = _units(tensor)
    name = tensor.attrs.get("long_name", tensor.name or "tensor")
    sub = _plane(tensor) if plane == "xz" else _full(tensor)
    asym = _ufunc(_k.skew_ratio, sub, core=[["i", "j"]], out_core=[[]])
    if plane == "xz":

        def kern(t):
            v, d, psi, u = _k.plane_principal(t, tol)
            return v, d, np.degrees(psi), u

        v, d, ang, u = _ufunc(
            kern,
            sub,
            core=[["i", "j"]],
            out_core=[["k"], ["i", "k"], [], []],
            sizes={"k": 2},
            n_out=4,
        )
        k = [1, 2]
    else:
        v, d = _ufunc(
            lambda t: _k.principal_3d(t, tol),
            sub,
            core=[["i", "j"]],
            out_core=[["k"], ["i", "k"]],
            sizes={"k": 3},
            n_out=2,
        )
        k = [1, 2, 3]
    out = xr.Dataset(
        {
            "value": v.assign_coords(k=k).assign_attrs(
                units=units, long_name=f"principal values of {name} (descending)"
            ),
            "direction": d.assign_coords(k=k, i=list(labels)).assign_attrs(
                units="1", long_name=f"principal directions of {name} (direction[..., :, k])"
            ),
            "asymmetry": asym.assign_attrs(
                units="1", long_name=f"antisymmetric fraction |T - T^T| / (2 |T|) of {name}"
            ),
        }
    )
    if plane == "xz":
        out["angle"] = ang.assign_attrs(
            units="degree",
            long_name=f"angle of the major principal direction of {name} from +x towards +z",
        )
        out["uniqueness"] = u.assign_attrs(
            units="1", long_name=f"uniqueness |l1 - l2| / (|l1| + |l2|) of {name} in (x, z)"
        )
    out.attrs.update(plane=str(plane), tol=tol)
    return out


def coaxiality(
    tau: xr.DataArray,
    D: xr.DataArray,
    *,
    deviatoric: bool = False,
    tol: float = DEFAULT_TOL,
) -> xr.DataArray:
    r"""Coaxiality θ of two tensors in the plane of rotation (the reference's §6.3).

    θ is the smallest angle between any in-plane principal direction of ``tau`` and any of
    ``D``: 0° for coaxial tensors, at most 45°. It has no sense: τ = -2D has θ = 0, as
    does a τ whose major axis lies along the minor axis of D. Use :func:`alignment` or
    :func:`major_axis_angle` for the sense (τ along D or against it).

    Parameters
    ----------
    tau, D : xarray.DataArray
        Dims (..., "i", "j"), coords ``i = j`` containing "x" and "z" (e.g.
        ``ds["shear_stress"]`` [Pa] and ``ds["strain_rate"]`` [s-1]); numpy- or
        dask-backed; broadcast against each other (labels must align exactly).
    deviatoric : bool
        Use :math:`D_{dev}` for ``D``. θ is unchanged by construction (accepted for a
        uniform signature with :func:`tensor_measures`).
    tol : float
        θ is NaN where either in-plane uniqueness (:func:`uniqueness`) is below ``tol``:
        repeated eigenvalues, zero tensors, NaN input.

    Returns
    -------
    xarray.DataArray
        θ [degree] in [0, 45], dims of the inputs without i and j, named "coaxiality".

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> def rot(a, deg):
    ...     c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    ...     m = np.zeros((3, 3)); m[0, 0], m[2, 2] = a * (c*c - s*s), -a * (c*c - s*s)
    ...     m[0, 2] = m[2, 0] = 2 * a * c * s
    ...     return xr.DataArray(m, dims=("i", "j"), coords={"i": list("xyz"), "j": list("xyz")})
    >>> round(float(coaxiality(rot(1.0, 10.0), rot(3.0, 40.0))), 9)
    30.0
    """
    func = "coaxiality"
    tol = _check_tol(tol, func)
    _check_tensor(tau, "tau", func)
    _check_tensor(D, "D", func)
    D = _maybe_dev(D, deviatoric, func, "D")
    theta = _ufunc(
        lambda a, b: np.degrees(_k.coaxiality_angle(a, b, tol)),
        _plane(tau),
        _plane(D),
        core=[["i", "j"], ["i", "j"]],
        out_core=[[]],
    )
    theta = _strip_ij(theta).rename("coaxiality")
    theta.attrs = {
        "units": "degree",
        "long_name": "coaxiality: smallest angle between principal directions of tau and D in (x, z)",
        "tol": tol,
        "deviatoric": int(bool(deviatoric)),
    }
    return theta


def major_axis_angle(
    tau: xr.DataArray,
    D: xr.DataArray,
    *,
    deviatoric: bool = False,
    tol: float = DEFAULT_TOL,
) -> xr.DataArray:
    r"""Signed angle from the major axis of ``D`` to the major axis of ``tau``, in (x, z).

    The major axis is the direction of the largest (most tensile) in-plane principal value;
    positive when the axis of ``tau`` is turned from +x towards +z relative to that of
    ``D``. Cortet et al. (2009) report -10°...10° in the flowing layer of a drum and up to
    35° in the quasi-static zone. ``coaxiality = min(|s|, 90 - |s|)``.

    Parameters
    ----------
    tau, D : xarray.DataArray
        As :func:`coaxiality`.
    deviatoric : bool
        Use :math:`D_{dev}` (the angle is unchanged by construction).
    tol : float
        NaN where either uniqueness is below ``tol``.

    Returns
    -------
    xarray.DataArray
        Angle [degree] in (-90, 90], named "major_axis_angle".
    """
    func = "major_axis_angle"
    tol = _check_tol(tol, func)
    _check_tensor(tau, "tau", func)
    _check_tensor(D, "D", func)
    D = _maybe_dev(D, deviatoric, func, "D")
    s = _ufunc(
        lambda a, b: np.degrees(_k.signed_major_angle(a, b, tol)),
        _plane(tau),
        _plane(D),
        core=[["i", "j"], ["i", "j"]],
        out_core=[[]],
    )
    s = _strip_ij(s).rename("major_axis_angle")
    s.attrs = {
        "units": "degree",
        "long_name": "signed angle from the major axis of D to that of tau in (x, z)",
        "tol": tol,
        "deviatoric": int(bool(deviatoric)),
    }
    return s


def uniqueness(tensor: xr.DataArray, *, deviatoric: bool = False) -> xr.DataArray:
    r"""Uniqueness of the in-plane principal values, :math:`|λ_1-λ_2|/(|λ_1|+|λ_2|)`.

    The reference's :math:`\zeta_\Delta` (for τ) and :math:`\delta_\Delta` (for D), eqs
    6.8-6.9: 1 when the two values have opposite signs, 0 when they are equal (principal
    directions undefined).

    Parameters
    ----------
    tensor : xarray.DataArray
        Dims (..., "i", "j") with "x" and "z" in the coords.
    deviatoric : bool
        Use the 3-D deviator of ``tensor``.

    Returns
    -------
    xarray.DataArray
        [1] in [0, 1]; NaN for the zero tensor and NaN input.
    """
    func = "uniqueness"
    _check_tensor(tensor, "tensor", func)
    t = _maybe_dev(tensor, deviatoric, func, "tensor")
    u = _ufunc(
        lambda a: _k.plane_uniqueness(*_k.plane_parts(a)),
        _plane(t),
        core=[["i", "j"]],
        out_core=[[]],
    )
    u = _strip_ij(u).rename("uniqueness")
    u.attrs = {
        "units": "1",
        "long_name": "uniqueness |l1 - l2| / (|l1| + |l2|) of in-plane principal values",
        "deviatoric": int(bool(deviatoric)),
    }
    return u


def colinearity(
    tau: xr.DataArray,
    D: xr.DataArray,
    *,
    deviatoric: bool = False,
    tol: float = DEFAULT_TOL,
) -> xr.DataArray:
    r"""Ratios of corresponding in-plane principal values, :math:`\zeta_k/\delta_k` (§6.4).

    Colinear tensors (τ = c D) have equal ratios, both c. Under Jop's law
    :math:`c = \sqrt2 \mu p / |D|`. The values correspond by principal direction, not by
    rank: :math:`\delta_k` is D's k-th value (major first) and :math:`\zeta_k` the value
    of τ whose direction is closer to D's k-th direction, so τ = -2D gives (-2, -2), not the
    (2, 2) of pairing sorted values.

    Parameters
    ----------
    tau, D : xarray.DataArray
        As :func:`coaxiality`.
    deviatoric : bool
        Use :math:`D_{dev}` (this changes the ratios where tr D ≠ 0).
    tol : float
        Ratio k is NaN where :math:`|\delta_k| \le` ``tol`` :math:`\max(|\delta_1|, |\delta_2|)`.

    Returns
    -------
    xarray.DataArray
        Dims (..., k) with ``k = [1, 2]`` (major, minor), units of τ over units of D
        (Pa s for Pa and s-1), named "colinearity".
    """
    func = "colinearity"
    tol = _check_tol(tol, func)
    _check_tensor(tau, "tau", func)
    _check_tensor(D, "D", func)
    Dm = _maybe_dev(D, deviatoric, func, "D")

    def kern(a, b):
        za = _k.pair_by_direction(_k.plane_principal(a, tol)[0], a, b, tol)
        db = _k.plane_principal(b, tol)[0]
        big = np.max(np.abs(db), axis=-1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            r = za / db
            ok = np.abs(db) > tol * big
        return np.where(ok, r, np.nan)

    r = _ufunc(
        kern,
        _plane(tau),
        _plane(Dm),
        core=[["i", "j"], ["i", "j"]],
        out_core=[["k"]],
        sizes={"k": 2},
    )
    r = _strip_ij(r).assign_coords(k=[1, 2]).rename("colinearity")
    r.attrs = {
        "units": _ratio_units(_units(tau), _units(D)),
        "long_name": "ratio of in-plane principal values zeta_k / delta_k of tau and D, paired by direction",
        "tol": tol,
        "deviatoric": int(bool(deviatoric)),
    }
    return r


def compressibility(D: xr.DataArray, *, tol: float = DEFAULT_TOL) -> xr.DataArray:
    r"""Compressibility :math:`|D_{vol}| / |D_{dev}|` (Frobenius norms, 3-D; §6.2).

    :math:`D_{vol} = \mathrm{tr}(D) I/3`, :math:`D_{dev} = D - D_{vol}`; 0 for an
    isochoric flow.

    Parameters
    ----------
    D : xarray.DataArray
        Dims (..., "i", "j") with coords ``i = j = ["x", "y", "z"]``.
    tol : float
        NaN where :math:`|D_{dev}| \le` ``tol`` :math:`|D|` (a purely volumetric D: the
        ratio would be rounding noise), for D = 0 and NaN input.

    Returns
    -------
    xarray.DataArray
        [1], named "compressibility".
    """
    func = "compressibility"
    tol = _check_tol(tol, func)
    _check_tensor(D, "D", func, labels=_AXES3)
    c = _ufunc(lambda a: _k.compressibility(a, tol), _full(D), core=[["i", "j"]], out_core=[[]])
    c = c.rename("compressibility")
    c.attrs = {"units": "1", "long_name": "compressibility |D_vol| / |D_dev|", "tol": tol}
    return c


def alignment(
    tau: xr.DataArray,
    D: xr.DataArray,
    *,
    deviatoric: bool = False,
) -> xr.DataArray:
    r"""Alignment cosine :math:`\tau:D / (|\tau||D|)` of two tensors (3-D, Frobenius).

    The sense that θ (:func:`coaxiality`) folds away: 1 where τ = cD with c > 0 (Jop's
    law), -1 where the stress opposes the strain rate, 0 for orthogonal tensors. For
    in-plane pure shears whose major axes make the angle ψ (:func:`major_axis_angle`) it
    is cos 2ψ. A traceless τ against a compressible D gives at most
    :math:`|D_{dev}|/|D|`; ``deviatoric=True`` measures the direction alone.

    Parameters
    ----------
    tau, D : xarray.DataArray
        Dims (..., "i", "j"), coords ``i = j = ["x", "y", "z"]``; symmetrised first.
    deviatoric : bool
        Use :math:`D_{dev}` for ``D``.

    Returns
    -------
    xarray.DataArray
        [1] in [-1, 1], named "alignment"; NaN where either tensor is zero or NaN.

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> D = xr.DataArray(np.diag([1.0, 0.0, -1.0]), dims=("i", "j"),
    ...                  coords={"i": ["x", "y", "z"], "j": ["x", "y", "z"]})
    >>> round(float(alignment(-2 * D, D)), 12), float(coaxiality(-2 * D, D))
    (-1.0, 0.0)
    """
    func = "alignment"
    _check_tensor(tau, "tau", func, labels=_AXES3)
    _check_tensor(D, "D", func, labels=_AXES3)
    D = _maybe_dev(D, deviatoric, func, "D")
    c = _ufunc(
        _k.alignment_cosine, _full(tau), _full(D), core=[["i", "j"], ["i", "j"]], out_core=[[]]
    )
    c = _strip_ij(c).rename("alignment")
    c.attrs = {
        "units": "1",
        "long_name": "alignment cosine tau:D / (|tau| |D|)",
        "deviatoric": int(bool(deviatoric)),
    }
    return c


def tensor_measures(
    tau: xr.DataArray | xr.Dataset,
    D: xr.DataArray | None = None,
    *,
    deviatoric: bool = False,
    tol: float = DEFAULT_TOL,
) -> xr.Dataset:
    r"""All isotropy and incompressibility measures of τ and D in one Dataset.

    Parameters
    ----------
    tau, D : xarray.DataArray
        As :func:`coaxiality`; ``D`` needs all of x, y, z for the compressibility. A field
        Dataset as ``tau`` (with ``D`` None) means its ``shear_stress`` and
        ``strain_rate``.
    deviatoric : bool
        Use :math:`D_{dev}` for the D-based measures (the reference's appendix B).
    tol : float
        Repeated-eigenvalue tolerance, as in :func:`coaxiality`.

    Returns
    -------
    xarray.Dataset
        ``coaxiality`` [degree], ``major_axis_angle`` [degree], ``alignment`` [1],
        ``stress_uniqueness``
        (ζΔ) [1], ``strain_rate_uniqueness`` (δΔ) [1], ``colinearity`` (..., k) (ζk/δk),
        ``compressibility`` [1].

    Examples
    --------
    >>> m = tensor_measures(gf.open("run.h5"))        # doctest: +SKIP
    >>> m["coaxiality"].where(m.inside).median()       # doctest: +SKIP
    """
    if isinstance(tau, xr.Dataset):
        if D is not None:
            raise TypeError(
                "tensor_measures: pass a field Dataset alone, or tau and D as DataArrays."
            )
        missing = [v for v in ("shear_stress", "strain_rate") if v not in tau]
        if missing:
            raise ValueError(
                f"tensor_measures: the Dataset lacks {missing}; got variables "
                f"{sorted(tau.data_vars)}. Fix: pass the Dataset of granflow.open."
            )
        tau, D = tau["shear_stress"], tau["strain_rate"]
    if D is None:
        raise TypeError("tensor_measures: D is missing; pass tau and D, or a field Dataset.")
    ds = xr.Dataset(
        {
            "coaxiality": coaxiality(tau, D, deviatoric=deviatoric, tol=tol),
            "major_axis_angle": major_axis_angle(tau, D, deviatoric=deviatoric, tol=tol),
            "alignment": alignment(tau, D, deviatoric=deviatoric),
            "stress_uniqueness": uniqueness(tau),
            "strain_rate_uniqueness": uniqueness(D, deviatoric=deviatoric),
            "colinearity": colinearity(tau, D, deviatoric=deviatoric, tol=tol),
            "compressibility": compressibility(D, tol=tol),
        }
    )
    ds["stress_uniqueness"].attrs["long_name"] = (
        "uniqueness zeta_Delta of in-plane principal values of tau"
    )
    ds["strain_rate_uniqueness"].attrs["long_name"] = (
        "uniqueness delta_Delta of in-plane principal values of D"
    )
    ds.attrs.update(deviatoric=int(bool(deviatoric)), tol=tol)
    return ds
