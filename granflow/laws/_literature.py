"""Published constants of the μ(I) and φ(I) laws, and the comparison of a fit with them.

The constants live in ``granflow/laws/literature.json`` (package data) with their
citations, as collected in :doc:`/science` from the reference thesis (§2.5, §6.5, §6.6);
each entry's ``checked`` field names where in the thesis's text its constants were read.
Frictions quoted as ``tan(angle)`` are stored as the published angle; an error quoted as
``± tan(δ)`` is read as an error in μ of tan(δ), not as δ in the angle (the entry's
``stderr_reading`` gives both). Each friction entry
records its stress norm: ``"jop"`` (μ = |τ|_J / p, the stress ratio of simple shear used by
da Cruz et al. and Jop et al.) or ``"frobenius"`` (μ = |τ| / p, the reference's eq 6.12).
:func:`literature` converts to the norm you ask for: every μ-proportional parameter scales
by √2, ``I0`` does not.
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources

import numpy as np
import xarray as xr

from ._laws import Kind, evaluate, get_law

__all__ = ["literature", "compare_with_literature", "format_literature_comparison", "citations"]


@lru_cache(maxsize=1)
def _load() -> dict:
    with (
        resources.files("granflow.laws")
        .joinpath("literature.json")
        .open("r", encoding="utf-8") as fh
    ):
        return json.load(fh)


def citations() -> dict[str, str]:
    """Full citation of every source key (``"jop_2005"`` -> ``"P. Jop, ..."``)."""
    return {k: v["citation"] for k, v in _load()["sources"].items()}


def _number(v) -> float:
    if v is None:
        return np.nan
    if isinstance(v, dict):
        if set(v) != {"tan_deg"}:
            raise ValueError(
                f"literature.json: a value must be a number, null or {{'tan_deg': x}}; got {v}."
            )
        return float(np.tan(np.radians(v["tan_deg"])))
    return float(v)


def _norm_scale(kind: str, from_norm: str | None, to_norm: str) -> float:
    """Factor that takes a μ-proportional parameter from ``from_norm`` to ``to_norm``."""
    if kind != "friction" or from_norm is None or from_norm == to_norm:
        return 1.0
    # mu_frobenius = sqrt(2) mu_jop
    return float(np.sqrt(2.0)) if to_norm == "frobenius" else float(1.0 / np.sqrt(2.0))


def literature(law: str, kind: Kind = "friction", *, norm: str = "jop") -> xr.Dataset:
    """Published constants of one law.

    Parameters
    ----------
    law : str
        Law name (``"jop"``, ``"power"``, ...).
    kind : {"friction", "packing"}
    norm : {"jop", "frobenius"}
        Express friction parameters in this norm (converted by √2 where the source used
        the other one).

    Returns
    -------
    xarray.Dataset
        Dims ``source`` (keys of the citation table) and ``param``: ``value`` and ``stderr``
        (NaN where not published); on ``source``: ``short``, ``citation``, ``rmse``
        (published, NaN if none), ``source_norm``, ``note``.

    Examples
    --------
    >>> lit = literature("jop")
    >>> round(float(lit["value"].sel(source="jop_2005", param="I0")), 3)
    0.279
    """
    lobj = get_law(law, kind)
    if norm not in ("jop", "frobenius"):
        raise ValueError(f"literature: norm must be 'jop' or 'frobenius'; got {norm!r}.")
    data = _load()
    entries = data[lobj.kind].get(lobj.name, [])
    src = data["sources"]
    keys, vals, errs, rmse, shorts, cites, norms, notes = [], [], [], [], [], [], [], []
    for e in entries:
        k = _norm_scale(lobj.kind, e.get("norm"), norm)
        scale = np.array([k if p in lobj.scales_with_mu else 1.0 for p in lobj.params])
        vals.append(np.array([_number(e["params"].get(p)) for p in lobj.params]) * scale)
        errs.append(np.array([_number(e.get("stderr", {}).get(p)) for p in lobj.params]) * scale)
        r = e.get("rmse")
        rmse.append(np.nan if r is None else float(r) * k)
        keys.append(e["source"])
        shorts.append(src[e["source"]]["short"])
        cites.append(src[e["source"]]["citation"])
        norms.append(e.get("norm", "none"))
        notes.append(e.get("note", ""))
    shape = (len(keys), lobj.n_params)
    obj = lambda x: ("source", np.array(x, dtype=object))  # noqa: E731
    return xr.Dataset(
        {
            "value": (
                ("source", "param"),
                np.reshape(vals, shape),
                {"units": "1", "long_name": "published value"},
            ),
            "stderr": (
                ("source", "param"),
                np.reshape(errs, shape),
                {"units": "1", "long_name": "published standard error"},
            ),
            "rmse": (
                "source",
                np.array(rmse, dtype=float),
                {"units": "1", "long_name": "published RMSE of the fit"},
            ),
            "short": obj(shorts),
            "citation": obj(cites),
            "source_norm": obj(norms),
            "note": obj(notes),
        },
        coords={"source": keys, "param": list(lobj.params)},
        attrs={
            "law": lobj.name,
            "kind": lobj.kind,
            "formula": lobj.formula,
            "norm": norm if lobj.kind == "friction" else "none",
        },
    )


def compare_with_literature(fit: xr.Dataset) -> xr.Dataset:
    """Compare a fit result with the published constants of its law.

    Parameters
    ----------
    fit : xarray.Dataset
        A result of :func:`~granflow.laws.fit_friction` or :func:`~granflow.laws.fit_packing`
        (friction literature is converted to the fit's norm).

    Returns
    -------
    xarray.Dataset
        Dims (``source``, ``param``): ``literature``, ``fitted``, ``ci_low``, ``ci_high``,
        ``z`` = (literature - fitted) / stderr of the fit, ``within_ci`` (bool); on
        ``source``: ``rmse_on_data``, the RMSE of the published law on the fit's own bins
        (NaN if a constant is unpublished), next to the fit's ``rmse``.
    """
    if not isinstance(fit, xr.Dataset) or "law" not in fit.attrs or "value" not in fit:
        raise ValueError(
            "compare_with_literature: pass a fit result of fit_friction/fit_packing "
            f"(a Dataset with 'value' on 'param' and attrs 'law', 'kind'); got {type(fit).__name__}."
        )
    extra = [d for d in fit["value"].dims if d != "param"]
    if extra:
        raise ValueError(
            f"compare_with_literature: the fit has dims {extra} besides 'param' (a fit with "
            f"by=); compare one entry, e.g. fit.sel({extra[0]}=...)."
        )
    norm = fit.attrs.get("norm", "jop")
    lit = literature(fit.attrs["law"], fit.attrs["kind"], norm=norm if norm != "none" else "jop")
    v = fit["value"].values
    se = fit["stderr"].values
    L = lit["value"].values
    with np.errstate(invalid="ignore", divide="ignore"):
        z = (L - v) / se
    within = (L >= fit["ci_low"].values) & (L <= fit["ci_high"].values)
    rmse_data = []
    for s in range(lit.sizes["source"]):
        if np.all(np.isfinite(L[s])) and "I" in fit:
            pred = evaluate(fit.attrs["law"], fit["I"].values, L[s], kind=fit.attrs["kind"])
            rmse_data.append(float(np.sqrt(np.mean((pred - fit["observed"].values) ** 2))))
        else:
            rmse_data.append(np.nan)
    b = lambda a: np.broadcast_to(a, L.shape).copy()  # noqa: E731
    return xr.Dataset(
        {
            "literature": (("source", "param"), L, {"units": "1"}),
            "fitted": (("source", "param"), b(v), {"units": "1"}),
            "ci_low": (("source", "param"), b(fit["ci_low"].values), {"units": "1"}),
            "ci_high": (("source", "param"), b(fit["ci_high"].values), {"units": "1"}),
            "z": (
                ("source", "param"),
                z,
                {"units": "1", "long_name": "(literature - fitted) / stderr"},
            ),
            "within_ci": (("source", "param"), within),
            "rmse_on_data": (
                "source",
                np.array(rmse_data),
                {"units": "1", "long_name": "RMSE of the published law on the fitted bins"},
            ),
            "rmse": ((), float(fit["rmse"]), {"units": "1", "long_name": "RMSE of the fit"}),
            "short": lit["short"],
        },
        coords={"source": lit["source"].values, "param": lit["param"].values},
        attrs=dict(lit.attrs),
    )


def format_literature_comparison(cmp: xr.Dataset) -> str:
    """Text table of :func:`compare_with_literature`."""
    lines = [
        f"{cmp.attrs['kind']} law {cmp.attrs['law']!r}: {cmp.attrs['formula']}"
        + (f"  (norm {cmp.attrs['norm']})" if cmp.attrs.get("norm", "none") != "none" else "")
    ]
    fitted = cmp["fitted"].isel(source=0) if cmp.sizes["source"] else None
    if fitted is not None:
        lines.append(
            "  this fit: "
            + ", ".join(
                f"{p} = {float(fitted.sel(param=p)):.4g} [{float(cmp['ci_low'].isel(source=0).sel(param=p)):.4g}, "
                f"{float(cmp['ci_high'].isel(source=0).sel(param=p)):.4g}]"
                for p in cmp["param"].values
            )
            + f"; RMSE {float(cmp['rmse']):.4g}"
        )
    for s in cmp["source"].values:
        row = cmp.sel(source=s)
        parts = []
        for p in cmp["param"].values:
            L = float(row["literature"].sel(param=p))
            if np.isfinite(L):
                mark = (
                    "in CI"
                    if bool(row["within_ci"].sel(param=p))
                    else f"z = {float(row['z'].sel(param=p)):+.1f}"
                )
                parts.append(f"{p} = {L:.4g} ({mark})")
            else:
                parts.append(f"{p} = n/a")
        r = float(row["rmse_on_data"])
        lines.append(
            f"  {str(row['short'].values):<24} "
            + ", ".join(parts)
            + (f"; RMSE on these bins {r:.4g}" if np.isfinite(r) else "")
        )
    return "\n".join(lines)
