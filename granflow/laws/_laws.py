r"""The μ(I) and φ(I) laws: definitions, parametrisations for fitting, evaluation.

Friction laws (:doc:`/science`, the μ(I) rheology; the reference's §2.5, §6.5), μ = |τ|_J / p:

=========  ===========================================  ==========================
name       formula                                      parameters
=========  ===========================================  ==========================
linear     μ = μ_min + b I              (da Cruz 2005)   ``mu_min, b``
jop        μ = μ1 + (μ2 - μ1) / (I0/I + 1)  (Jop 2005)   ``mu1, mu2, I0``
loglinear  μ = c + d ln I + e I         (reference)      ``c, d, e``
=========  ===========================================  ==========================

Packing-fraction laws (§6.6):

===========  ==================================  =====================
name         formula                             parameters
===========  ==================================  =====================
linear       φ = φ_max - a I    (da Cruz 2005)   ``phi_max, a``
power        φ = φ_max - b I^c  (Hatano 2007)    ``phi_max, b, c``
exponential  φ = φ_max exp(-d I^f) (Pathmathas)  ``phi_max, d, f``
===========  ==================================  =====================

``ln`` is the natural logarithm (the reference writes "log" without a base; its fitted
``d`` is quoted as printed). Every law is defined for I ≥ 0 (the log-linear law for I > 0);
:func:`evaluate` returns NaN outside.

For fitting, the scale parameters ``I0`` (jop) and the exponents ``c`` (power) and ``f``
(exponential) are positive and fitted as their logarithms (bounded, see ``Law.bounds``); for
fixed values of those the laws are linear in the other parameters (the exponential one after
taking logs), which gives the fitter a global grid-search start (variable projection) over
I from 1e-6 to 1 -- no user start values needed.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import xarray as xr

__all__ = ["Law", "FRICTION_LAWS", "PACKING_LAWS", "get_law", "evaluate", "law_names"]

Kind = Literal["friction", "packing"]


@dataclass(frozen=True)
class Law:
    """One μ(I) or φ(I) law.

    Attributes
    ----------
    name : str
        Short name (``"jop"``), unique within its kind.
    kind : {"friction", "packing"}
    params : tuple of str
        Parameter names in order (the ``param`` coordinate of a fit).
    formula : str
        Human-readable formula.
    title : str
        Who proposed it.
    func : callable
        ``func(I, *params) -> y`` on float arrays (I ≥ 0).
    jac : callable
        ``jac(I, *params) -> (n, p)`` derivatives with respect to the natural parameters.
    log_params : tuple of str
        Parameters fitted as logarithms (positive by construction).
    bounds : dict
        ``{name: (low, high)}`` for the log-fitted parameters (natural units).
    scales_with_mu : tuple of str
        Parameters proportional to μ (they change by √2 between norms).
    needs_positive_I : bool
        The law is undefined at I = 0.
    """

    name: str
    kind: Kind
    params: tuple[str, ...]
    formula: str
    title: str
    func: Callable = field(repr=False)
    jac: Callable = field(repr=False)
    log_params: tuple[str, ...] = ()
    bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    scales_with_mu: tuple[str, ...] = ()
    needs_positive_I: bool = False

    @property
    def n_params(self) -> int:
        return len(self.params)

    def __call__(self, I, *params):
        return self.func(np.asarray(I, dtype=np.float64), *params)


# ------------------------------------------------------------------ friction laws
def _lin(I, p0, s):
    return p0 + s * I


def _lin_jac(I, p0, s):
    return np.stack([np.ones_like(I), I], axis=-1)


def _jop(I, mu1, mu2, I0):
    # (I0/I + 1)^-1 written as I/(I0 + I): exact at I = 0 (gives mu1), no division by 0
    w = I / (I0 + I)
    return mu1 + (mu2 - mu1) * w


def _jop_jac(I, mu1, mu2, I0):
    w = I / (I0 + I)
    return np.stack([1.0 - w, w, -(mu2 - mu1) * I / (I0 + I) ** 2], axis=-1)


def _loglin(I, c, d, e):
    with np.errstate(divide="ignore", invalid="ignore"):
        return c + d * np.log(I) + e * I


def _loglin_jac(I, c, d, e):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.stack([np.ones_like(I), np.log(I), I], axis=-1)


# ------------------------------------------------------------------ packing laws
def _plin(I, phi_max, a):
    return phi_max - a * I


def _plin_jac(I, phi_max, a):
    return np.stack([np.ones_like(I), -I], axis=-1)


def _pow(I, phi_max, b, c):
    return phi_max - b * I**c


def _pow_jac(I, phi_max, b, c):
    Ic = I**c
    with np.errstate(divide="ignore", invalid="ignore"):
        lnI = np.where(I > 0, np.log(np.where(I > 0, I, 1.0)), 0.0)
    return np.stack([np.ones_like(I), -Ic, -b * Ic * lnI], axis=-1)


def _exp(I, phi_max, d, f):
    return phi_max * np.exp(-d * I**f)


def _exp_jac(I, phi_max, d, f):
    If = I**f
    E = np.exp(-d * If)
    with np.errstate(divide="ignore", invalid="ignore"):
        lnI = np.where(I > 0, np.log(np.where(I > 0, I, 1.0)), 0.0)
    return np.stack([E, -phi_max * If * E, -phi_max * d * If * lnI * E], axis=-1)


FRICTION_LAWS: dict[str, Law] = {
    "linear": Law(
        "linear",
        "friction",
        ("mu_min", "b"),
        "mu = mu_min + b I",
        "da Cruz et al. (2005), linear",
        _lin,
        _lin_jac,
        scales_with_mu=("mu_min", "b"),
    ),
    "jop": Law(
        "jop",
        "friction",
        ("mu1", "mu2", "I0"),
        "mu = mu1 + (mu2 - mu1) / (I0 / I + 1)",
        "Jop et al. (2005), sigmoid",
        _jop,
        _jop_jac,
        log_params=("I0",),
        bounds={"I0": (1e-9, 1e3)},
        scales_with_mu=("mu1", "mu2"),
    ),
    "loglinear": Law(
        "loglinear",
        "friction",
        ("c", "d", "e"),
        "mu = c + d ln(I) + e I",
        "reference thesis (2017), log-linear",
        _loglin,
        _loglin_jac,
        scales_with_mu=("c", "d", "e"),
        needs_positive_I=True,
    ),
}

PACKING_LAWS: dict[str, Law] = {
    "linear": Law(
        "linear",
        "packing",
        ("phi_max", "a"),
        "phi = phi_max - a I",
        "da Cruz et al. (2005), linear",
        _plin,
        _plin_jac,
    ),
    "power": Law(
        "power",
        "packing",
        ("phi_max", "b", "c"),
        "phi = phi_max - b I^c",
        "Hatano (2007), power law",
        _pow,
        _pow_jac,
        log_params=("c",),
        bounds={"c": (1e-3, 20.0)},
    ),
    "exponential": Law(
        "exponential",
        "packing",
        ("phi_max", "d", "f"),
        "phi = phi_max exp(-d I^f)",
        "Pathmathas (2015), exponential",
        _exp,
        _exp_jac,
        log_params=("f",),
        bounds={"f": (1e-3, 20.0)},
    ),
}

_LAWS = {"friction": FRICTION_LAWS, "packing": PACKING_LAWS}


def law_names(kind: Kind) -> list[str]:
    """Names of the laws of one kind (``"friction"`` or ``"packing"``)."""
    _check_kind(kind, "law_names")
    return list(_LAWS[kind])


def _check_kind(kind, func):
    if kind not in _LAWS:
        raise ValueError(f"{func}: kind must be 'friction' or 'packing'; got {kind!r}.")


def get_law(law: str | Law, kind: Kind = "friction") -> Law:
    """The :class:`Law` called ``law`` among the laws of ``kind``.

    Examples
    --------
    >>> get_law("jop").params
    ('mu1', 'mu2', 'I0')
    >>> get_law("power", kind="packing").formula
    'phi = phi_max - b I^c'
    """
    if isinstance(law, Law):
        return law
    _check_kind(kind, "get_law")
    table = _LAWS[kind]
    if law not in table:
        other = "packing" if kind == "friction" else "friction"
        hint = f" ({law!r} is a {other} law: pass kind={other!r})" if law in _LAWS[other] else ""
        raise ValueError(f"unknown {kind} law {law!r}; expected one of {sorted(table)}{hint}.")
    return table[law]


def _param_vector(law: Law, params) -> np.ndarray:
    if isinstance(params, xr.Dataset):
        if "value" not in params or "param" not in params.dims:
            raise ValueError(
                f"evaluate: params Dataset must be a fit result with 'value' on dim 'param'; "
                f"got variables {list(params.data_vars)}."
            )
        extra = [d for d in params["value"].dims if d != "param"]
        if extra:
            raise ValueError(
                f"evaluate: the fit has dims {extra} besides 'param' (a fit with by=); "
                f"select one entry first, e.g. fit.sel({extra[0]}=...)."
            )
        names = [str(p) for p in params["param"].values]
        if names != list(law.params):
            raise ValueError(
                f"evaluate: the fit has parameters {names}, law {law.name!r} needs "
                f"{list(law.params)}."
            )
        return params["value"].values.astype(np.float64)
    if isinstance(params, Mapping):
        missing = [p for p in law.params if p not in params]
        extra = [p for p in params if p not in law.params]
        if missing or extra:
            raise ValueError(
                f"evaluate: {law.kind} law {law.name!r} needs parameters {list(law.params)}; "
                f"got {sorted(params)} (missing {missing}, unexpected {extra})."
            )
        return np.array([float(params[p]) for p in law.params])
    vec = np.asarray(params, dtype=np.float64).ravel()
    if vec.size != law.n_params:
        raise ValueError(
            f"evaluate: {law.kind} law {law.name!r} needs {law.n_params} parameters "
            f"{list(law.params)}; got {vec.size}."
        )
    return vec


def evaluate(
    law: str | Law | xr.Dataset,
    I,
    params: Mapping[str, float] | Sequence[float] | xr.Dataset | None = None,
    *,
    kind: Kind = "friction",
):
    """Evaluate a μ(I) or φ(I) law on an array of inertial numbers.

    Parameters
    ----------
    law : str, Law or xarray.Dataset
        A law name (with ``kind``), a :class:`Law`, or a fit result of
        :func:`~granflow.laws.fit_friction` / :func:`~granflow.laws.fit_packing` (then
        ``params`` and ``kind`` come from it).
    I : array_like or xarray.DataArray
        Inertial numbers [1].
    params : mapping, sequence or xarray.Dataset
        Parameter values by name, in the law's order, or a fit result.
    kind : {"friction", "packing"}
        Which table ``law`` names (``"linear"`` exists in both).

    Returns
    -------
    numpy.ndarray or xarray.DataArray
        μ(I) or φ(I) [1], same shape (a DataArray with I's coords when I is one); NaN
        where I < 0, I is NaN, or (log-linear) I = 0.

    Examples
    --------
    >>> evaluate("linear", [0.0, 0.1], {"mu_min": 0.25, "b": 1.1}).round(3).tolist()
    [0.25, 0.36]
    >>> evaluate("jop", [0.279], [0.4, 0.6, 0.279]).round(3).tolist()
    [0.5]
    """
    if isinstance(law, xr.Dataset):
        fit = law
        if "law" not in fit.attrs or "kind" not in fit.attrs:
            raise ValueError(
                "evaluate: a Dataset passed as law must be a fit result (attrs 'law' and "
                f"'kind'); got attrs {sorted(fit.attrs)}."
            )
        law_obj = get_law(fit.attrs["law"], fit.attrs["kind"])
        vec = _param_vector(law_obj, fit if params is None else params)
    else:
        law_obj = get_law(law, kind)
        if params is None:
            raise ValueError(
                f"evaluate: law {law_obj.name!r} needs parameters {list(law_obj.params)}; "
                "pass params= (a mapping, a sequence or a fit result)."
            )
        vec = _param_vector(law_obj, params)
    is_da = isinstance(I, xr.DataArray)
    x = np.asarray(I.values if is_da else I, dtype=np.float64)
    bad = ~np.isfinite(x) | (x < 0) | ((x == 0) if law_obj.needs_positive_I else False)
    safe = np.where(bad, 1.0, x)
    with np.errstate(all="ignore"):
        y = np.where(bad, np.nan, law_obj.func(safe, *vec))
    if is_da:
        quantity = "effective friction" if law_obj.kind == "friction" else "packing fraction"
        return xr.DataArray(
            y,
            dims=I.dims,
            coords=I.coords,
            name="friction_law" if law_obj.kind == "friction" else "packing_law",
            attrs={
                "units": "1",
                "long_name": f"{quantity} from the {law_obj.name} law ({law_obj.formula})",
            },
        )
    return y
