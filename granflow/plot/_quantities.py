"""Scalar map quantities of the reference's figure set, computed from a contract Dataset.

Each quantity is a scalar field on (..., x, z) derived from the variables of the Dataset
returned by :func:`granflow.open` (:doc:`/dataset`): tensor norms are Frobenius norms
``|A| = sqrt(A_ij A_ij)`` (:doc:`/science`, Conventions). This module needs only xarray, so
the ``ds.granflow`` accessor registers without importing matplotlib.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import xarray as xr

__all__ = ["QUANTITIES", "Quantity", "quantity"]


def _norm(da: xr.DataArray, dims: tuple[str, ...]) -> xr.DataArray:
    # Frobenius norm over the component dims; NaN stays NaN (skipna=False)
    return np.sqrt((da**2).sum(dims, skipna=False))


def _vector_norm(name: str):
    return lambda ds: _norm(ds[name], ("i",))


def _tensor_norm(name: str):
    return lambda ds: _norm(ds[name], ("i", "j"))


def _variable(name: str):
    return lambda ds: ds[name]


def _relative_gradient_error(ds: xr.Dataset) -> xr.DataArray:
    with np.errstate(invalid="ignore", divide="ignore"):
        num = _norm(ds["velocity_gradient_stderr"], ("i", "j"))
        den = _norm(ds["velocity_gradient"], ("i", "j"))
        return xr.where(den > 0, num / den, np.nan)


def _compressibility(ds: xr.Dataset) -> xr.DataArray:
    """``|D_vol| / |D_dev|`` with ``D_vol = tr(D) I/3`` and ``D_dev = D - D_vol``."""
    D = ds["strain_rate"]
    tr = xr.dot(
        D, xr.DataArray(np.eye(3), dims=("i", "j"), coords={"i": D.i, "j": D.j}), dim=("i", "j")
    )
    vol = np.abs(tr) / np.sqrt(3.0)  # |tr(D) I / 3| = |tr D| sqrt(3) / 3
    dev = np.sqrt(np.maximum((D**2).sum(("i", "j"), skipna=False) - tr**2 / 3.0, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        return xr.where(dev > 0, vol / dev, np.nan)


@dataclass(frozen=True)
class Quantity:
    """A scalar map quantity: how to compute it, its label, units and default scale."""

    name: str
    symbol: str
    long_name: str
    units: str
    needs: tuple[str, ...]
    compute: Callable[[xr.Dataset], xr.DataArray]
    log: bool = False
    cmap: str = "viridis"
    diverging: bool = False
    #: colour limits fixed by the definition (None: the finite range of the data)
    limits: tuple[float, float] | None = None

    def __call__(self, ds: xr.Dataset) -> xr.DataArray:
        missing = [v for v in self.needs if v not in ds.variables]
        if missing:
            notes = ds.attrs.get("notes", "")
            raise KeyError(
                f"quantity {self.name!r} ({self.long_name}) needs the Dataset variable(s) "
                f"{', '.join(map(repr, missing))}, which this Dataset lacks"
                + (f" (its notes say: {notes})" if notes else "")
                + "; open the run with granflow.open so that every contract field is derived"
            )
        out = self.compute(ds)
        out = out.rename(self.name)
        out.attrs = {"units": self.units, "long_name": self.long_name, "symbol": self.symbol}
        return out


QUANTITIES: dict[str, Quantity] = {
    q.name: q
    for q in [
        Quantity("speed", "|v|", "speed", "m s-1", ("velocity",), _vector_norm("velocity")),
        Quantity(
            "stress_kinetic_norm",
            "|σk|",
            "kinetic stress magnitude",
            "Pa",
            ("stress_kinetic",),
            _tensor_norm("stress_kinetic"),
            log=True,
            cmap="magma",
        ),
        Quantity(
            "stress_contact_norm",
            "|σc|",
            "contact stress magnitude",
            "Pa",
            ("stress_contact",),
            _tensor_norm("stress_contact"),
            cmap="magma",
        ),
        Quantity(
            "stress_norm",
            "|σ|",
            "stress magnitude",
            "Pa",
            ("stress",),
            _tensor_norm("stress"),
            cmap="magma",
        ),
        Quantity(
            "shear_stress_norm",
            "|τ|",
            "shear stress magnitude",
            "Pa",
            ("shear_stress",),
            _tensor_norm("shear_stress"),
            cmap="magma",
        ),
        Quantity(
            "pressure", "p", "pressure", "Pa", ("pressure",), _variable("pressure"), cmap="magma"
        ),
        Quantity(
            "packing_fraction",
            "φ",
            "packing fraction",
            "1",
            ("packing_fraction",),
            _variable("packing_fraction"),
            cmap="cividis",
        ),
        Quantity(
            "density", "ρ", "density", "kg m-3", ("density",), _variable("density"), cmap="cividis"
        ),
        Quantity(
            "velocity_gradient_norm",
            "|L|",
            "velocity gradient magnitude",
            "s-1",
            ("velocity_gradient",),
            _tensor_norm("velocity_gradient"),
        ),
        Quantity(
            "velocity_gradient_relative_error",
            "|S_L|/|L|",
            "relative standard error of the velocity gradient",
            "1",
            ("velocity_gradient", "velocity_gradient_stderr"),
            _relative_gradient_error,
            log=True,
            cmap="plasma",
        ),
        Quantity(
            "shear_rate",
            "|γ̇|",
            "shear rate",
            "s-1",
            ("shear_rate",),
            _variable("shear_rate"),
            log=True,
        ),
        Quantity(
            "inertial_number",
            "I",
            "inertial number",
            "1",
            ("inertial_number",),
            _variable("inertial_number"),
            log=True,
            cmap="plasma",
        ),
        Quantity(
            "divergence",
            "div v",
            "velocity divergence",
            "s-1",
            ("divergence",),
            _variable("divergence"),
            cmap="RdBu_r",
            diverging=True,
        ),
        Quantity(
            "compressibility",
            "|D_vol|/|D_dev|",
            "volumetric over deviatoric strain rate",
            "1",
            ("strain_rate",),
            _compressibility,
            log=True,
            cmap="plasma",
        ),
        Quantity(
            "friction", "μ", "effective friction |τ|_J/p", "1", ("friction",), _variable("friction")
        ),
        Quantity(
            "coaxiality",
            "θ",
            "coaxiality of τ and D",
            "degree",
            ("coaxiality",),
            _variable("coaxiality"),
            cmap="cividis",
        ),
        # τ:D / (|τ||D|): the sense that θ folds away (1: τ along D, −1: against it)
        Quantity(
            "alignment",
            "τ:D/(|τ||D|)",
            "alignment cosine of τ and D",
            "1",
            ("alignment",),
            _variable("alignment"),
            cmap="RdBu_r",
            diverging=True,
            limits=(-1.0, 1.0),
        ),
        Quantity(
            "bead_count",
            "N",
            "bead centres per bin",
            "1",
            ("bead_count",),
            _variable("bead_count"),
            cmap="Greys",
        ),
    ]
}


def quantity(ds: xr.Dataset, name: str) -> xr.DataArray:
    """A scalar map quantity of the reference's figure set, computed from ``ds``.

    Parameters
    ----------
    ds : xarray.Dataset
        A Dataset of the granflow contract (from :func:`granflow.open`).
    name : str
        A key of :data:`QUANTITIES` (``"speed"``, ``"shear_stress_norm"``,
        ``"compressibility"``, ...) or any scalar variable of ``ds`` on (x, z).

    Returns
    -------
    xarray.DataArray
        The quantity on the dims of ``ds`` without the tensor components, with ``units``,
        ``long_name`` and ``symbol`` attributes. Tensor magnitudes are Frobenius norms.

    Raises
    ------
    KeyError
        When ``name`` is unknown or ``ds`` lacks a variable the quantity needs.

    Examples
    --------
    >>> speed = quantity(ds, "speed")  # doctest: +SKIP
    """
    if name in QUANTITIES:
        return QUANTITIES[name](ds)
    if name in ds.data_vars:
        da = ds[name]
        extra = [d for d in da.dims if d in ("i", "j")]
        if extra:
            da = _norm(da, tuple(extra)).assign_attrs(
                units=ds[name].attrs.get("units", ""),
                long_name=f"|{ds[name].attrs.get('long_name', name)}|",
            )
        return da
    raise KeyError(
        f"unknown map quantity {name!r}: expected one of {', '.join(sorted(QUANTITIES))} "
        f"or a variable of the Dataset ({', '.join(map(str, ds.data_vars))})"
    )
