r"""Intensive continuum fields from pooled bin moments — the one place they are derived.

With the moments of :mod:`granflow.fields._moments` of a bin (summed over the ``T``
snapshots pooled into it: ``moment_snapshots``) and the effective volume
``V = T V_bin``:

=====================  ==============================================================
field                  from the moments
=====================  ==============================================================
``bead_count``         :math:`N`
``density``            :math:`\rho = \sum m / V`
``packing_fraction``   :math:`\phi = \sum V(\text{sphere} \cap \text{bin}) / V`
``velocity``           :math:`\bar v = \sum m v / \sum m`
``stress_kinetic``     :math:`\sigma^k = -(\sum m v \otimes v - \sum m\, \bar v \otimes \bar v) / V`
                       (``kinetic_stress="mean"``, default); ``"regression"``:
                       :math:`\sigma^k + (\sum m / N)\, G / V`, see below
``stress_contact``     :math:`\sigma^c = -\sum w\, f \otimes x_{\alpha\beta} / V`
``stress``             :math:`\sigma = \sigma^k + \sigma^c` (tension positive)
``pressure``           :math:`p = -\operatorname{tr}\sigma / 3`
``shear_stress``       :math:`\tau = \sigma + p I`
``velocity_gradient``  :math:`L` by regression of :math:`v_\alpha = v_0 + L (x_\alpha - x_0)`
``strain_rate``        :math:`D = (L + L^T)/2`; ``divergence`` :math:`\operatorname{tr} D`
``shear_rate``         :math:`|\dot\gamma| = \sqrt2 |D_{xz}|`, the Frobenius norm of the (x, z)
                       block of D (``shear_rate="in_plane"``, default; ``"full"``: all of D)
``inertial_number``    :math:`I = \sqrt2 |D_{xz}| d \sqrt{\rho_p / p}`, NaN where p <= 0
``friction``           :math:`\mu = |\tau|_J / p`, :math:`|\tau|_J = \sqrt{\tau_{ij}\tau_{ij}/2}`, NaN where p <= 0
``coaxiality``         θ between the principal directions of τ and D in (x, z)
                       (:func:`granflow.fields._tensors.coaxiality`), folded into [0°, 45°]
``alignment``          :math:`\tau:D/(|\tau||D|)`, the sense θ folds away
                       (:func:`granflow.fields._tensors.alignment`)
=====================  ==============================================================

Regression (positions relative to the bin centre, sums centred by the bin means,
:math:`S_{xx} = \sum \hat x \hat x^T`, :math:`S_{vx} = \sum \hat v \hat x^T`):

- ``method="full"``: multivariate least squares :math:`L = S_{vx} S_{xx}^{-1}` over all three
  components of x (bins span y, so y is a regressor too). Unbiased for any positions.
  Standard error :math:`s_{L_{ij}} = \sqrt{RSS_i/(N-4)\,(S_{xx}^{-1})_{jj}}` with
  :math:`RSS_i = (S_{vv})_{ii} - \sum_j L_{ij} (S_{vx})_{ij}`. Needs N >= 4 points not on
  one plane (NaN otherwise: :math:`\det S_{xx} \le 10^{-10} \bar s^3`, with
  :math:`\bar s` the mean diagonal of :math:`S_{xx}`), and N >= 5 for the standard error.
  An axis with no spread at all (every point at one y, as in a 2-D set) is dropped from
  the regressors: its column of L is NaN and the others are the in-plane least squares
  (N >= 3, dof N - 3). In thin, badly conditioned bins (e.g. a sliver under the free
  surface) the full method stays unbiased but its variance is large: the standard error
  says so, mask on it.
- ``method="componentwise"``: the reference's nine 1-D regressions
  :math:`L_{ij} = (S_{vx})_{ij}/(S_{xx})_{jj}`, :math:`S_{ij} = \sqrt{\sum(\hat v_i - L_{ij}\hat x_j)^2 /
  ((N-2) (S_{xx})_{jj})}`. Biased where the position components are correlated within a
  bin (the regressors are not orthogonal); NaN where :math:`(S_{xx})_{jj}` vanishes, stderr
  needs N >= 3.

Kinetic stress about the regression (``kinetic_stress="regression"``). The default
:math:`\sigma^k` is the fluctuation about the bin's *mean* velocity, so it also holds the
mean shear across the bin: for :math:`v = \dot\gamma z\,\hat x` in a uniform bin of
height h, :math:`-\sigma^k_{xx}` exceeds :math:`\rho T` by :math:`\rho\dot\gamma^2 h^2/12`
(~3 Pa at :math:`\dot\gamma` = 20 s-1, h = 2.5 d = 7.5 mm, ρ = 1500 kg m-3). The option
takes the fluctuation about the regression :math:`\bar v + L\hat x` instead. With the
centred unweighted sums above and any L, the residuals :math:`r = \hat v - L\hat x` have

.. math::

   \sum r r^T = S_{vv} - G, \qquad G = L S_{vx}^T + S_{vx} L^T - L S_{xx} L^T

(:math:`G = L S_{xx} L^T` for the least-squares L: the residuals are orthogonal to
:math:`\hat x`). granflow stores the regression sums unweighted and the momentum sums
mass-weighted, so the option subtracts G weighted by the bin's mean bead mass,
:math:`\sigma^k_\mathrm{reg} = \sigma^k + (\sum m / N)\, G / V`: exactly
:math:`-\sum m\, r r^T / V` when the beads of a bin have equal masses (the default scene),
and for unequal masses the mean-mass approximation of it (it takes the bead mass as
uncorrelated with position and velocity within the bin). It pools exactly: from pooled moments it is the
fluctuation about the pooled regression. Its residuals have :math:`N - 4` degrees of
freedom against the mean's :math:`N - 1`; with hundreds of pooled samples per bin the
difference (3/N of ρT) is far below the shear term it removes. An axis without spread (a
2-D set) has a NaN column of L that contributes nothing (its :math:`\hat x` is zero).

Shear rate (``shear_rate="in_plane"``, the default). Bins span the whole periodic y and the
drum's mean flow is in the (x, z) plane, so the y column of L (the gradient along the
periodic axis) and its y row (the gradient of the mean axial velocity, which is zero) are
fitted to noise of standard error :math:`\sqrt{T (S_{xx}^{-1})_{jj}}`. That noise adds in
quadrature to :math:`|D|`: it biases :math:`\dot\gamma` and I upward where the shear is
low. ``shear_rate`` and ``inertial_number`` therefore use the (x, z) block,
:math:`|D_{xz}| = \sqrt{D_{xx}^2 + 2D_{xz}^2 + D_{zz}^2}`; ``shear_rate="full"`` gives the
reference's :math:`\sqrt2|D|` of the whole tensor. ``strain_rate``, ``velocity_gradient``,
``divergence`` and ``alignment`` keep the full tensor.

NaN rules: ``velocity`` is NaN in empty bins; the regression fields are NaN where
``count < min_count`` (default 4) or the positions are degenerate; ``inertial_number`` is
NaN where p <= 0 or D is NaN, ``friction`` where p <= 0. An empty bin has zero density, packing
fraction and kinetic stress (no matter, no momentum flux); its contact stress is whatever
branch segments cross it. With ``kinetic_stress="regression"`` an occupied bin whose
regression is NaN has a NaN ``stress_kinetic`` (and stress, pressure, friction, I): it is
not replaced by the mean-velocity value. ``shear_rate="in_plane"`` needs only the x and z
columns of L, so a 2-D set (no spread in y) has a finite shear rate. Residual sums of
squares below zero by round-off are set to 0.

Absent moments make absent fields, with a sentence in ``ds.attrs["notes"]``: no
``moment_virial`` (no contacts stored) → no ``stress_contact`` and, because a kinetic-only
stress is not the stress of a dense flow, no ``stress``, ``pressure``, ``shear_stress``,
``inertial_number``, ``friction``, ``coaxiality``, ``alignment`` either (``stress_kinetic`` stays).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Literal

import numpy as np
import xarray as xr

from . import _kernels, _moments

__all__ = ["derive", "derive_arrays", "FIELD_ATTRS", "FIELD_NAMES"]

#: field -> (units, long_name)
FIELD_ATTRS: dict[str, tuple[str, str]] = {
    "bead_count": ("1", "bead centres in the bin"),
    "density": ("kg m-3", "bulk density"),
    "packing_fraction": ("1", "packing fraction (exact sphere-bin overlap)"),
    "velocity": ("m s-1", "density-weighted mean velocity"),
    "stress_kinetic": ("Pa", "kinetic stress about the bin mean velocity (tension positive)"),
    "stress_contact": ("Pa", "contact stress (tension positive)"),
    "stress": ("Pa", "total stress (tension positive)"),
    "pressure": ("Pa", "pressure -tr(stress)/3"),
    "shear_stress": ("Pa", "deviatoric stress tau = stress + p I"),
    "velocity_gradient": ("s-1", "velocity gradient L = dv_i/dx_j by regression"),
    "velocity_gradient_stderr": ("s-1", "standard error of the regression velocity gradient"),
    "strain_rate": ("s-1", "strain rate D = (L + L^T)/2"),
    "divergence": ("s-1", "velocity divergence tr D"),
    "shear_rate": ("s-1", "shear rate sqrt(2)|D_xz|, the in-plane (x, z) block of D"),
    "inertial_number": ("1", "inertial number sqrt(2)|D_xz| d sqrt(rho_p/p)"),
    "friction": ("1", "effective friction |tau|_J / p (Jop norm)"),
    "coaxiality": ("degree", "angle between principal directions of tau and D in (x, z)"),
    "alignment": ("1", "alignment cosine tau:D / (|tau| |D|)"),
}
FIELD_NAMES = tuple(FIELD_ATTRS)
#: long_name of the fields whose definition the non-default options change
_OPTION_LONG_NAMES = {
    ("kinetic_stress", "regression"): {
        "stress_kinetic": "kinetic stress about the bin's velocity regression (tension positive)"
    },
    ("shear_rate", "full"): {
        "shear_rate": "shear rate sqrt(2)|D|, the full tensor",
        "inertial_number": "inertial number sqrt(2)|D| d sqrt(rho_p/p), the full tensor",
    },
}

_COMPONENTS = ["x", "y", "z"]
_DET_TOL = 1e-10  # relative det(Sxx) below which positions are taken as coplanar
_VAR_TOL = 1e-12  # centred second moment below this fraction of the raw one: no spread


#: bins from which the per-bin kernels of derive run in two halves, one in a pool thread
#: (10 frames of the 55 x 40 bins of the benchmark drum are 22 000)
CONCURRENT_BINS = 20_000


def _bins_in_two(kernel, n_bins: int, *args) -> None:
    """``kernel(*args)`` over bins ``0..n_bins``; on many bins (:data:`CONCURRENT_BINS`,
    two cores) the second half runs in the fields' pool thread while this thread runs
    the first.

    The kernels (:func:`~granflow.fields._kernels.regression_bins`,
    :func:`~granflow.fields._derive_kernels.derive_bins`) are nogil loops in which bin
    b reads and writes only row b of their arrays, with their own scratch arrays: the
    halves give the values of one call, bit for bit. Every array argument with
    ``n_bins`` rows is cut to the half's rows (absent inputs and outputs are empty).
    granflow.open derives a block of frames after its moment kernels have finished,
    when the pool threads are idle.
    """
    if n_bins < CONCURRENT_BINS or (os.cpu_count() or 1) < 2:
        kernel(*args)
        return
    half = n_bins // 2

    def rows(lo: int, hi: int) -> list:
        return [
            a[lo:hi] if isinstance(a, np.ndarray) and a.ndim and a.shape[0] == n_bins else a
            for a in args
        ]

    second = _moments._pool().submit(kernel, *rows(half, n_bins))
    try:
        kernel(*rows(0, half))
    finally:
        second.result()


def regression(n, s1, s2, u1, cvx, qvv, *, method: str = "full", min_count: int = 4):
    """Velocity gradient and its standard error from the regression moments.

    Plain stacked arrays: ``n`` (...), ``s1`` (..., 3), ``s2`` (..., 3, 3), ``u1`` (..., 3),
    ``cvx`` (..., 3, 3) = Σ v_i x̂_j, ``qvv`` (..., 3, 3). Returns ``(L, stderr)``, each
    (..., 3, 3), NaN where undefined (see the module notes). Never raises on degenerate
    input. The work is a numba kernel (:func:`granflow.fields._kernels.regression_bins`).
    """
    if method not in ("full", "componentwise"):
        raise ValueError(f"derive: method must be 'full' or 'componentwise'; received {method!r}.")
    n = np.asarray(n, dtype=np.float64)
    lead = n.shape

    def flat(a, tail):
        # a view where the layout allows (the stacked records of stack_moments): numba
        # reads strided arrays, and six copies of them cost more than the kernel
        return np.asarray(a, dtype=np.float64).reshape((-1,) + tail)

    lg = np.empty(lead + (3, 3))
    se = np.empty(lead + (3, 3))
    _bins_in_two(
        _kernels.regression_bins,
        int(np.prod(lead, dtype=np.int64)),
        flat(n, ()),
        flat(s1, (3,)),
        flat(s2, (3, 3)),
        flat(u1, (3,)),
        flat(cvx, (3, 3)),
        flat(qvv, (3, 3)),
        method == "full",
        float(max(int(min_count), 1)),
        _VAR_TOL,
        _DET_TOL,
        lg.reshape(-1, 3, 3),
        se.reshape(-1, 3, 3),
    )
    return lg, se


#: core (tensor) dims of each moment and field
MOMENT_CORE = {
    "count": (),
    "snapshots": (),
    "mass": (),
    "volume": (),
    "momentum": ("i",),
    "position": ("i",),
    "velocity": ("i",),
    "momentum_flux": ("i", "j"),
    "position_position": ("i", "j"),
    "velocity_position": ("i", "j"),
    "velocity_velocity": ("i", "j"),
    "virial": ("i", "j"),
}
_INPUT_ORDER = (
    "mass",
    "volume",
    "momentum",
    "momentum_flux",
    "virial",
    "position",
    "position_position",
    "velocity",
    "velocity_position",
    "velocity_velocity",
)
_VEC = {"velocity"}
_TEN = {
    "stress_kinetic",
    "stress_contact",
    "stress",
    "shear_stress",
    "velocity_gradient",
    "velocity_gradient_stderr",
    "strain_rate",
}
_FIELD_CORE = {n: (("i",) if n in _VEC else ("i", "j") if n in _TEN else ()) for n in FIELD_ATTRS}


def _in_plane_norm(dd):
    """Frobenius norm of the (x, z) block of D (..., 3, 3): sqrt(D_xx² + 2 D_xz² + D_zz²).

    The y row and column are left out on purpose: bins span the whole periodic y, so the
    regression's y column of L is fitted to noise, and the mean flow of the drum has no
    y velocity; see the module notes (shear rate).
    """
    return np.sqrt(
        dd[..., 0, 0] ** 2 + dd[..., 2, 2] ** 2 + dd[..., 0, 2] ** 2 + dd[..., 2, 0] ** 2
    )


def mean_shear_flux(n, s1, s2, u1, cvx, lg):
    r"""The part of the velocity second moment that the regression explains, G (..., 3, 3).

    With the centred unweighted sums :math:`S_{xx}`, :math:`S_{vx}` (see the module notes)
    and any gradient ``lg`` = L, the residuals :math:`r = \hat v - L\hat x` have
    :math:`\sum r r^T = S_{vv} - G` with
    :math:`G = L S_{vx}^T + S_{vx} L^T - L S_{xx} L^T` (= :math:`L S_{xx} L^T` for the
    least-squares L). Units m2 s-2. NaN where L is NaN, except that the NaN column of an
    axis with no spread (whose :math:`\hat x` is zero for every point) counts as zero.
    """
    n = np.asarray(n, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        nn = np.where(n > 0, n, np.nan)[..., None, None]
        sxx = s2 - s1[..., :, None] * s1[..., None, :] / nn
        svx = cvx - u1[..., :, None] * s1[..., None, :] / nn
    nan = np.isnan(lg)
    # a dead axis makes a whole NaN column in a bin whose other columns are finite
    dead = nan.all(axis=-2, keepdims=True) & ~nan.all(axis=(-1, -2), keepdims=True)
    lz = np.where(dead, 0.0, lg)
    svx = np.where(dead, 0.0, svx)
    sxx = np.where(dead | np.swapaxes(dead, -1, -2), 0.0, sxx)
    lsx = np.einsum("...ik,...jk->...ij", lz, svx)  # L S_vx^T
    return lsx + np.swapaxes(lsx, -1, -2) - np.einsum("...ik,...kl,...jl->...ij", lz, sxx, lz)


def _regress(mo, method, min_count):
    """The velocity gradient and its standard error from the moments ``mo`` (both
    definitions of the fields take it from the same regression)."""
    return regression(
        mo["count"],
        mo["position"],
        mo["position_position"],
        mo["velocity"],
        mo["velocity_position"],
        mo["velocity_velocity"],
        method=method,
        min_count=min_count,
    )


def _fields_numpy(*arrays, names, outputs, method, min_count, d, rho_p, kinetic_stress, shear_rate):
    """All fields from the moment arrays (core dims last), in plain numpy."""
    mo = dict(zip(names, arrays[:-1]))
    vol = np.asarray(arrays[-1], dtype=np.float64)
    res: dict[str, np.ndarray] = {}
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if "density" in outputs:
            res["density"] = mo["mass"] / vol
        if "packing_fraction" in outputs:
            res["packing_fraction"] = mo["volume"] / vol
        if "velocity_gradient" in outputs:
            lg, se = _regress(mo, method, min_count)
            dd = 0.5 * (lg + np.swapaxes(lg, -1, -2))
            res["velocity_gradient"], res["velocity_gradient_stderr"], res["strain_rate"] = (
                lg,
                se,
                dd,
            )
            res["divergence"] = dd[..., 0, 0] + dd[..., 1, 1] + dd[..., 2, 2]
            norm = (
                _in_plane_norm(dd) if shear_rate == "in_plane" else np.sqrt((dd**2).sum((-1, -2)))
            )
            res["shear_rate"] = np.sqrt(2.0) * norm
        if "velocity" in outputs:
            mass = mo["mass"]
            pm = np.where(mass > 0, mass, np.nan)
            res["velocity"] = mo["momentum"] / pm[..., None]
            p_ = mo["momentum"]
            mean_flux = np.where(
                (mass > 0)[..., None, None],
                p_[..., :, None] * p_[..., None, :] / pm[..., None, None],
                0.0,
            )
            flux = mo["momentum_flux"] - mean_flux
            if kinetic_stress == "regression":
                # the fluctuation about the regression, not about the bin mean: take away
                # the mean shear across the bin, G, weighted by the mean bead mass M/N (exact
                # for equal masses, see the module notes); an empty bin keeps zero flux
                g = mean_shear_flux(
                    mo["count"],
                    mo["position"],
                    mo["position_position"],
                    mo["velocity"],
                    mo["velocity_position"],
                    res["velocity_gradient"],
                )
                cnt = np.where(mo["count"] > 0, mo["count"], np.nan)
                shear = np.where(
                    (mass > 0)[..., None, None], (mass / cnt)[..., None, None] * g, 0.0
                )
                flux = flux - shear
            res["stress_kinetic"] = -flux / vol[..., None, None]
        if "stress_contact" in outputs:
            res["stress_contact"] = -mo["virial"] / vol[..., None, None]
        if "stress" in outputs:
            s = res["stress_kinetic"] + res["stress_contact"]
            p = -(s[..., 0, 0] + s[..., 1, 1] + s[..., 2, 2]) / 3.0
            tau = s + p[..., None, None] * np.eye(3)
            pos = p > 0
            pp = np.where(pos, p, np.nan)
            res["stress"], res["pressure"], res["shear_stress"] = s, p, tau
            res["friction"] = np.sqrt((tau**2).sum((-1, -2)) / 2.0) / pp
        if "inertial_number" in outputs:
            p = res["pressure"]
            res["inertial_number"] = (
                res["shear_rate"] * d * np.sqrt(rho_p / np.where(p > 0, p, np.nan))
            )
    return tuple(res[o] for o in outputs)


def _fields_compiled(
    *arrays,
    names,
    outputs,
    method,
    min_count,
    d,
    rho_p,
    kinetic_stress,
    shear_rate,
    tensors=False,
):
    """:func:`_fields_numpy` in one compiled pass per bin
    (:func:`granflow.fields._derive_kernels.derive_bins`), plus ``coaxiality`` (degrees)
    and ``alignment`` when ``tensors``: the same fields to round-off, in the order of
    ``outputs`` (then coaxiality, alignment). ``_fields_numpy`` stays as the reference
    definition (tests/fields/test_derive_kernel.py compares the two)."""
    from . import _derive_kernels
    from ._tensors import DEFAULT_TOL

    mo = dict(zip(names, arrays[:-1]))
    shapes = [np.shape(mo[h])[: np.ndim(mo[h]) - len(MOMENT_CORE[h])] for h in names]
    lead = np.broadcast_shapes(np.shape(arrays[-1]), *shapes)
    n_bins = int(np.prod(lead, dtype=np.int64))

    def flat(a, core):
        # a view where the layout allows (the records of stack_moments), as regression()
        a = np.asarray(a, dtype=np.float64)
        if a.shape != lead + core:
            a = np.broadcast_to(a, lead + core)
        return a.reshape((n_bins,) + core)

    def get(name, core):
        return flat(mo[name], core) if name in mo else np.empty((0,) + core)

    def out(name, core):
        return np.empty((n_bins,) + core) if name in outputs else np.empty((0,) + core)

    regress = "velocity_gradient" in outputs
    kinetic = "velocity" in outputs
    stress = "stress" in outputs
    res: dict[str, np.ndarray] = {}
    if regress:
        lg, se = _regress(mo, method, min_count)
        res["velocity_gradient"] = np.broadcast_to(lg, lead + (3, 3)).reshape(lead + (3, 3))
        res["velocity_gradient_stderr"] = np.broadcast_to(se, lead + (3, 3)).reshape(lead + (3, 3))
    kinetic_regression = kinetic and regress and kinetic_stress == "regression"
    tensors = bool(tensors and stress and regress)
    inertial = "inertial_number" in outputs
    o = {
        name: out(name, (3,) * len(_FIELD_CORE[name]))
        for name in (
            "density",
            "packing_fraction",
            "velocity",
            "stress_kinetic",
            "stress_contact",
            "stress",
            "pressure",
            "shear_stress",
            "friction",
            "strain_rate",
            "divergence",
            "shear_rate",
            "inertial_number",
        )
    }
    o["coaxiality"] = np.empty(n_bins if tensors else 0)
    o["alignment"] = np.empty(n_bins if tensors else 0)
    _bins_in_two(
        _derive_kernels.derive_bins,
        n_bins,
        flat(mo["count"], ()),
        flat(arrays[-1], ()),
        get("mass", ()),
        get("volume", ()),
        get("momentum", (3,)) if kinetic else np.empty((0, 3)),
        get("momentum_flux", (3, 3)) if kinetic else np.empty((0, 3, 3)),
        get("virial", (3, 3)),
        get("position", (3,)) if regress else np.empty((0, 3)),
        get("position_position", (3, 3)) if regress else np.empty((0, 3, 3)),
        get("velocity", (3,)) if regress else np.empty((0, 3)),
        get("velocity_position", (3, 3)) if regress else np.empty((0, 3, 3)),
        res["velocity_gradient"].reshape(n_bins, 3, 3) if regress else np.empty((0, 3, 3)),
        "density" in outputs,
        "packing_fraction" in outputs,
        kinetic,
        "stress_contact" in outputs,
        regress,
        kinetic_regression,
        shear_rate == "full",
        inertial,
        float(d) if inertial else 0.0,
        float(rho_p) if inertial else 0.0,
        tensors,
        DEFAULT_TOL,
        *(o[k] for k in o),
    )
    for name, arr in o.items():
        if name in outputs or (tensors and name in ("coaxiality", "alignment")):
            res[name] = arr.reshape(lead + (3,) * len(_FIELD_CORE[name]))
    extra = ["coaxiality", "alignment"] if tensors else []
    return tuple(res[k] for k in [*outputs, *extra])


def _numpy_lead(ds: xr.Dataset, names: list[str]) -> tuple[str, ...] | None:
    """The leading dims of the moments when :func:`_derive_arrays` applies, else None.

    That is when every moment is in memory (not dask) and laid out as
    ``lead + (x, z) + core`` with the same ``lead``, ``bin_volume`` is on ``(x, z)`` and
    the tensor labels are ``i = j = [x, y, z]``: the layout :func:`moments_to_dataset`,
    :func:`pool` and :func:`granflow.open` give.
    """
    count = ds.variables["moment_count"]
    if count.dims[-2:] != ("x", "z"):
        return None
    lead = count.dims[:-2]
    for h in [*names, "snapshots"]:
        v = ds.variables[f"moment_{h}"]
        if v.chunks is not None or v.dims != (*lead, "x", "z", *MOMENT_CORE[h]):
            return None
    if ds.variables["bin_volume"].dims != ("x", "z"):
        return None
    for c in ("i", "j"):
        if c in ds.coords and list(ds.coords[c].values) != _COMPONENTS:
            return None
        if c not in ds.coords and any(c in ds.variables[f"moment_{h}"].dims for h in names):
            return None
    return lead


def _derive_arrays(ds, out, names, outputs, kw, lead, tensors, renamed):
    """derive on in-memory moments: the same numpy functions on the arrays, and one
    Dataset built from Variables (no apply_ufunc, selections, transposes or merges:
    ~25 ms of xarray a call, the whole cost of a one-frame derive)."""
    arrays = [ds.variables[f"moment_{h}"].values for h in names]
    vol = ds.variables["bin_volume"].values * ds.variables["moment_snapshots"].values
    fields = _field_arrays(arrays, vol, outputs, kw, tensors)
    variables = {}
    for name in FIELD_ATTRS:
        if name in fields:
            arr, core = fields[name]
            units, long_name = FIELD_ATTRS[name]
            variables[name] = xr.Variable(
                (*lead, "x", "z", *core),
                arr,
                {"units": units, "long_name": renamed.get(name, long_name)},
            )
    for name, var in out.data_vars.items():
        variables[name] = var.variable
    return xr.Dataset(variables, coords=ds.coords)


def _field_arrays(arrays, vol, outputs, kw, tensors) -> dict:
    """name -> (array, core dims) of every field, from the moment arrays (in the order
    ``kw["names"]``, count first) and the effective volume ``vol`` (lead..., x, z)."""
    results = _fields_compiled(*arrays, vol, tensors=tensors, **kw) if outputs else ()
    fields = {"bead_count": (arrays[0], ())}
    names = [*outputs, "coaxiality", "alignment"] if tensors else outputs
    for name, arr in zip(names, results):
        fields[name] = (arr, _FIELD_CORE.get(name, ()))
    return fields


def _field_arrays_numpy(arrays, vol, outputs, kw, tensors) -> dict:
    """:func:`_field_arrays` through the numpy reference (:func:`_fields_numpy` and the
    tensor kernels): the definition the compiled kernel is tested against."""
    results = _fields_numpy(*arrays, vol, **kw) if outputs else ()
    fields = {"bead_count": (arrays[0], ())}
    for name, arr in zip(outputs, results):
        fields[name] = (arr, _FIELD_CORE[name])
    if tensors:
        from . import _tensor_kernels as tk
        from ._tensors import DEFAULT_TOL

        tau, dd = fields["shear_stress"][0], fields["strain_rate"][0]
        plane = [0, 2]  # (x, z) of i = j = [x, y, z]
        with np.errstate(invalid="ignore", divide="ignore"):
            theta = tk.coaxiality_angle(
                tau[..., plane, :][..., :, plane], dd[..., plane, :][..., :, plane], DEFAULT_TOL
            )
            fields["coaxiality"] = (np.degrees(theta), ())
            fields["alignment"] = (tk.alignment_cosine(tau, dd), ())
    return fields


def derive_arrays(
    moments: Mapping[str, np.ndarray],
    bin_volume: np.ndarray,
    *,
    bead_diameter: float | None = None,
    particle_density: float | None = None,
    method: Literal["full", "componentwise"] = "full",
    min_count: int = 4,
    kinetic_stress: Literal["mean", "regression"] = "mean",
    shear_rate: Literal["in_plane", "full"] = "in_plane",
) -> dict[str, np.ndarray]:
    """:func:`derive` on plain arrays, without Datasets: for readers that stream frames.

    Parameters
    ----------
    moments : dict of str to ndarray
        Moment name (a key of ``MOMENT_DIMS``, ``count`` and ``snapshots`` required) ->
        array of shape ``lead + (nx, nz) + core`` (e.g. :func:`frame_moments` outputs
        stacked along a leading time axis).
    bin_volume : (nx, nz) ndarray
        ``Grid.bin_volume`` (m3).
    bead_diameter, particle_density, method, min_count, kinetic_stress, shear_rate
        As for :func:`derive` (no ``attrs`` to fall back on: pass d and ρ_p for the
        inertial number).

    Returns
    -------
    dict of str to ndarray
        The fields :func:`derive` would add (same names, values bit for bit, dims
        ``lead + (x, z) + core``), without units or notes; the ``moment_*`` variables
        are not repeated.

    Examples
    --------
    >>> import numpy as np
    >>> from granflow.fields import Grid, frame_moments
    >>> g = Grid(np.array([0.0, 1.0]), np.array([0.0, 1.0]), 1.0)
    >>> rng = np.random.default_rng(0)
    >>> x = rng.random((50, 3)); v = np.c_[2.0 * x[:, 2], 0 * x[:, :2]]
    >>> f = derive_arrays(frame_moments(g, x, v, None, np.ones(50)), g.bin_volume)
    >>> round(float(f["velocity_gradient"][0, 0, 0, 2]), 12)
    2.0
    """
    for key, value, allowed in (
        ("method", method, ("full", "componentwise")),
        ("kinetic_stress", kinetic_stress, ("mean", "regression")),
        ("shear_rate", shear_rate, ("in_plane", "full")),
    ):
        if value not in allowed:
            raise ValueError(
                f"derive_arrays: {key} must be one of {allowed}; received {value!r} (see derive)."
            )
    for need in ("count", "snapshots"):
        if need not in moments:
            raise ValueError(
                f"derive_arrays: no {need!r} moment (received {sorted(moments)}); pass the "
                "outputs of granflow.fields.frame_moments."
            )
    d = (
        None
        if bead_diameter is None
        else _attr_number(xr.Dataset(), bead_diameter, "bead_diameter")
    )
    rho_p = (
        None
        if particle_density is None
        else _attr_number(xr.Dataset(), particle_density, "particle_density")
    )
    have = set(moments)
    outputs, stress, regress = _plan(have, d, rho_p, kinetic_stress, {})
    names = ["count"] + [h for h in _INPUT_ORDER if h in have]
    kw = {
        "names": names,
        "outputs": outputs,
        "method": method,
        "min_count": int(min_count),
        "d": d,
        "rho_p": rho_p,
        "kinetic_stress": kinetic_stress,
        "shear_rate": shear_rate,
    }
    arrays = [np.asarray(moments[h]) for h in names]
    vol = np.asarray(bin_volume, dtype=np.float64) * np.asarray(moments["snapshots"])
    fields = _field_arrays(arrays, vol, outputs, kw, stress and regress)
    return {name: fields[name][0] for name in FIELD_ATTRS if name in fields}


def _derive_xarray(ds, out, names, outputs, kw, tensors, attrs, renamed):
    """derive through xarray.apply_ufunc: any layout, dask stays lazy."""
    inputs = [ds[f"moment_{h}"] for h in names] + [ds["bin_volume"] * ds["moment_snapshots"]]
    core_in = [list(MOMENT_CORE[h]) for h in names] + [[]]
    results: tuple = ()
    if outputs:
        results = xr.apply_ufunc(
            _fields_compiled
            if len(outputs) > 1
            else (lambda *a, **k: _fields_compiled(*a, **k)[0]),
            *inputs,
            input_core_dims=core_in,
            output_core_dims=[list(_FIELD_CORE[o]) for o in outputs],
            kwargs=kw,
            dask="parallelized",
            output_dtypes=[np.float64] * len(outputs),
        )
        if len(outputs) == 1:
            results = (results,)
    f: dict[str, xr.DataArray] = {"bead_count": ds["moment_count"]}
    for name, arr in zip(outputs, results):
        core = _FIELD_CORE[name]
        lead = [dd for dd in arr.dims if dd not in core]
        f[name] = arr.transpose(*lead, *core)
    if tensors:
        try:
            from ._tensors import alignment, coaxiality
        except ImportError:
            coaxiality = None
            _add_note(
                attrs, "coaxiality, alignment: absent, granflow.fields._tensors is not available."
            )
        if coaxiality is not None:
            f["coaxiality"] = coaxiality(f["shear_stress"], f["strain_rate"])
            f["alignment"] = alignment(f["shear_stress"], f["strain_rate"])
    new = {}
    for name, arr in f.items():
        units, long_name = FIELD_ATTRS[name]
        long_name = renamed.get(name, long_name)
        arr = arr.copy(deep=False)  # never alias the attrs of an input variable
        arr.attrs = {"units": units, "long_name": long_name}
        new[name] = arr
    out = out.assign(new)  # one merge, not one per variable
    order = [n for n in FIELD_ATTRS if n in out.data_vars] + [
        n for n in out.data_vars if n not in FIELD_ATTRS
    ]
    return out[order]


def _plan(have: set, d, rho_p, kinetic_stress: str, attrs: dict):
    """The fields the moments ``have`` allow, in order, with a note in ``attrs`` for each
    absence; returns ``(outputs, stress, regress)``."""
    outputs: list[str] = []
    if "mass" in have:
        outputs.append("density")
    else:
        _add_note(
            attrs, "density, velocity, stress_kinetic: absent, the file gives no particle masses."
        )
    if "volume" in have:
        outputs.append("packing_fraction")
    else:
        _add_note(attrs, "packing_fraction: absent, the file gives no particle radii.")
    kinetic = {"mass", "momentum", "momentum_flux"} <= have
    if kinetic:
        outputs += ["velocity", "stress_kinetic"]
    elif "mass" in have:
        _add_note(attrs, "velocity, stress_kinetic: absent, the file gives no velocities.")
    stress = False
    if "virial" in have:
        outputs.append("stress_contact")
        if kinetic:
            stress = True
            outputs += ["stress", "pressure", "shear_stress", "friction"]
        else:
            _add_note(
                attrs,
                "stress and the fields from it: absent, the kinetic stress needs masses and velocities.",
            )
    else:
        _add_note(
            attrs,
            "stress_contact, stress, pressure, shear_stress, inertial_number, friction, "
            "coaxiality, alignment: absent, no contacts were stored (a kinetic-only stress would "
            "misstate the stress of a dense flow, so it is not substituted).",
        )
    regress = {"velocity", "velocity_position", "velocity_velocity"} <= have
    if regress:
        outputs += [
            "velocity_gradient",
            "velocity_gradient_stderr",
            "strain_rate",
            "divergence",
            "shear_rate",
        ]
    else:
        _add_note(
            attrs,
            "velocity_gradient, strain_rate, divergence, shear_rate, inertial_number, "
            "coaxiality, alignment: absent, the file gives no velocities.",
        )
    if kinetic and kinetic_stress == "regression" and not regress:
        raise ValueError(
            "derive: kinetic_stress='regression' needs the regression moments "
            "(moment_velocity, moment_velocity_position, moment_velocity_velocity), which "
            "this Dataset lacks; use kinetic_stress='mean' or bin the particles again with "
            "granflow.fields.frame_moments."
        )
    inertial = stress and regress and d is not None and rho_p is not None
    if inertial:
        outputs.append("inertial_number")
    elif stress and regress:
        _add_note(attrs, "inertial_number: absent, give bead_diameter and particle_density.")

    return outputs, stress, regress


def _add_note(attrs: dict, text: str) -> None:
    notes = attrs.get("notes")
    if notes is None or (isinstance(notes, str) and not notes):
        attrs["notes"] = text
    elif isinstance(notes, str):
        if text not in notes:
            attrs["notes"] = notes + "\n" + text
    else:
        lst = list(np.atleast_1d(notes))
        if text not in lst:
            attrs["notes"] = lst + [text]


def _attr_number(ds: xr.Dataset, value, key: str) -> float | None:
    if value is None:
        value = ds.attrs.get(key)
    if value is None:
        return None
    value = float(value)
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"derive: {key} must be a positive number; received {value!r}.")
    return value


def derive(
    ds: xr.Dataset,
    *,
    bead_diameter: float | None = None,
    particle_density: float | None = None,
    method: Literal["full", "componentwise"] = "full",
    min_count: int = 4,
    kinetic_stress: Literal["mean", "regression"] = "mean",
    shear_rate: Literal["in_plane", "full"] = "in_plane",
) -> xr.Dataset:
    r"""Continuum fields from the ``moment_*`` variables of a Dataset.

    Parameters
    ----------
    ds : xarray.Dataset
        Moments from :func:`moments_to_dataset` (possibly pooled, with any leading dims:
        time, rpm, ...); numpy- or dask-backed (dask stays lazy).
    bead_diameter : float, optional
        Bead diameter d (m) of the inertial number; default ``ds.attrs["bead_diameter"]``.
    particle_density : float, optional
        Particle material density ρ_p (kg m-3); default ``ds.attrs["particle_density"]``.
        Without d and ρ_p the inertial number is absent (with a note).
    method : {"full", "componentwise"}
        Regression for the velocity gradient (see the module notes): full multivariate
        least squares (default, unbiased) or the reference's nine 1-D regressions.
    min_count : int
        Fewest particle samples (summed over pooled snapshots) for the regression fields;
        fewer give NaN. At least 4 are needed by the full method in any case.
    kinetic_stress : {"mean", "regression"}
        ``stress_kinetic`` from the velocity fluctuation about the bin's mean velocity
        (default, the reference's definition) or about the bin's regression
        :math:`\bar v + L(x - \bar x)`, which leaves out the mean shear across the bin
        (:math:`\rho\dot\gamma^2 h^2/12` for a uniform bin of height h). "regression" makes
        ``stress_kinetic`` (and the stress fields) NaN where ``velocity_gradient`` is NaN
        in an occupied bin; see the module notes.
    shear_rate : {"in_plane", "full"}
        ``shear_rate`` and ``inertial_number`` from the (x, z) block of D (default: the
        y row and column of the periodic axis are regression noise) or from the whole
        tensor (the reference's, biased upward where the shear is low). ``strain_rate``
        is the full D either way.

    Returns
    -------
    xarray.Dataset
        The fields of the contract (:doc:`/dataset`) (units and long_name on each), plus the
        ``moment_*`` variables (so :func:`pool` stays exact). ``attrs["notes"]`` says why
        any field is absent; ``attrs["fields_method"]``, ``attrs["fields_min_count"]``,
        ``attrs["fields_kinetic_stress"]`` and ``attrs["fields_shear_rate"]`` record the
        choices.

    Examples
    --------
    >>> import numpy as np
    >>> from granflow.fields import Grid, frame_moments, moments_to_dataset
    >>> g = Grid(np.array([0.0, 1.0]), np.array([0.0, 1.0]), 1.0)
    >>> rng = np.random.default_rng(0)
    >>> x = rng.random((50, 3)); v = np.c_[2.0 * x[:, 2], 0 * x[:, :2]]
    >>> m = frame_moments(g, x, v, None, np.ones(50))
    >>> f = derive(moments_to_dataset([m], g, [0.0], [0]))
    >>> round(float(f.velocity_gradient.sel(i="x", j="z")[0, 0, 0]), 12)
    2.0
    """
    if not isinstance(ds, xr.Dataset):
        raise TypeError(
            f"derive: expected an xarray.Dataset of moment_* variables; received {type(ds).__name__}."
        )
    if method not in ("full", "componentwise"):
        raise ValueError(f"derive: method must be 'full' or 'componentwise'; received {method!r}.")
    if kinetic_stress not in ("mean", "regression"):
        raise ValueError(
            f"derive: kinetic_stress must be 'mean' (fluctuation about the bin's mean velocity) "
            f"or 'regression' (about the bin's velocity regression); received {kinetic_stress!r}."
        )
    if shear_rate not in ("in_plane", "full"):
        raise ValueError(
            f"derive: shear_rate must be 'in_plane' (the (x, z) block of D) or 'full' (the "
            f"whole tensor); received {shear_rate!r}."
        )
    min_count = int(min_count)
    have = {v[len("moment_") :] for v in ds.data_vars if v.startswith("moment_")}
    for need in ("count", "snapshots"):
        if need not in have:
            raise ValueError(
                f"derive: the Dataset has no moment_{need} variable (it has "
                f"{sorted('moment_' + h for h in have)}); build it with "
                "granflow.fields.moments_to_dataset."
            )
    if "bin_volume" not in ds.coords:
        raise ValueError(
            "derive: the Dataset lacks the bin_volume coordinate (m3) on (x, z); build it with granflow.fields.moments_to_dataset."
        )
    d = _attr_number(ds, bead_diameter, "bead_diameter")
    rho_p = _attr_number(ds, particle_density, "particle_density")

    drop = [v for v in ds.data_vars if v in FIELD_ATTRS or v.endswith("_sem")]
    out = ds.drop_vars(drop)
    attrs = dict(ds.attrs)

    outputs, stress, regress = _plan(have, d, rho_p, kinetic_stress, attrs)

    names = ["count"] + [h for h in _INPUT_ORDER if h in have]
    kw = {
        "names": names,
        "outputs": outputs,
        "method": method,
        "min_count": min_count,
        "d": d,
        "rho_p": rho_p,
        "kinetic_stress": kinetic_stress,
        "shear_rate": shear_rate,
    }
    renamed: dict[str, str] = {}
    for option in (("kinetic_stress", kinetic_stress), ("shear_rate", shear_rate)):
        renamed.update(_OPTION_LONG_NAMES.get(option, {}))
    lead = _numpy_lead(ds, names)
    if lead is not None:
        out = _derive_arrays(ds, out, names, outputs, kw, lead, stress and regress, renamed)
    else:
        out = _derive_xarray(ds, out, names, outputs, kw, stress and regress, attrs, renamed)
    attrs["fields_method"] = method
    attrs["fields_min_count"] = min_count
    attrs["fields_kinetic_stress"] = kinetic_stress
    attrs["fields_shear_rate"] = shear_rate
    if d is not None:
        attrs["bead_diameter"] = d
    if rho_p is not None:
        attrs["particle_density"] = rho_p
    out.attrs = attrs
    return out
