"""Law definitions, evaluation, Jacobians and the literature constants."""

from __future__ import annotations

import json
from importlib import resources

import numpy as np
import pytest
import xarray as xr
from _law_data import FRICTION_TRUE, PACKING_TRUE, law_dataset

import granflow.laws as gl
from granflow.laws import FRICTION_LAWS, PACKING_LAWS, evaluate


def test_analytic_values():
    t = np.tan(np.radians([20.9, 32.76]))
    jop = {"mu1": t[0], "mu2": t[1], "I0": 0.279}
    # sigmoid: mu1 at I = 0, the mean at I = I0, mu2 as I -> infinity
    v = evaluate("jop", [0.0, 0.279, 1e12], jop)
    np.testing.assert_allclose(v, [t[0], t.mean(), t[1]], rtol=1e-10)
    assert evaluate("loglinear", [1.0], {"c": 0.5, "d": 0.02, "e": 1.0})[0] == pytest.approx(1.5)
    assert evaluate("loglinear", [np.e], [0.0, 1.0, 0.0])[0] == pytest.approx(1.0)
    assert evaluate("power", [1.0], PACKING_TRUE["power"], kind="packing")[0] == pytest.approx(
        0.61 - 0.11
    )
    assert evaluate("power", [0.0], PACKING_TRUE["power"], kind="packing")[0] == pytest.approx(0.61)
    e = PACKING_TRUE["exponential"]
    assert evaluate("exponential", [1.0], e, kind="packing")[0] == pytest.approx(
        0.613 * np.exp(-0.191)
    )
    assert evaluate("linear", [0.5], [0.6, 0.2], kind="packing")[0] == pytest.approx(0.5)


def test_undefined_inputs_are_nan_without_warnings():
    with np.errstate(all="raise"):
        v = evaluate("loglinear", [-1.0, 0.0, np.nan, 0.1], FRICTION_TRUE["loglinear"])
        assert np.isnan(v[:3]).all() and np.isfinite(v[3])
        w = evaluate("power", [-0.1, 0.0, np.inf], PACKING_TRUE["power"], kind="packing")
        assert np.isnan(w[0]) and w[1] == pytest.approx(0.61) and np.isnan(w[2])


def test_dataarray_in_dataarray_out():
    I = xr.DataArray(np.geomspace(1e-4, 1, 5), dims="bin", coords={"bin": np.arange(5)})
    mu = evaluate("jop", I, FRICTION_TRUE["jop"])
    assert isinstance(mu, xr.DataArray) and mu.dims == ("bin",) and mu.attrs["units"] == "1"
    assert "jop" in mu.attrs["long_name"]


@pytest.mark.parametrize(
    "law", [*FRICTION_LAWS.values(), *PACKING_LAWS.values()], ids=lambda l: f"{l.kind}-{l.name}"
)
def test_jacobian_against_central_differences(law):
    I = np.geomspace(1e-6, 1, 25)
    true = (FRICTION_TRUE if law.kind == "friction" else PACKING_TRUE)[law.name]
    p = np.array([true[k] for k in law.params])
    J = law.jac(I, *p)
    for k in range(law.n_params):
        h = 1e-6 * max(abs(p[k]), 1e-3)
        up, dn = p.copy(), p.copy()
        up[k] += h
        dn[k] -= h
        fd = (law.func(I, *up) - law.func(I, *dn)) / (2 * h)
        # central difference error O(h^2 f''') ~ 1e-10 relative here
        np.testing.assert_allclose(J[:, k], fd, rtol=1e-6, atol=1e-9)


def test_evaluate_from_fit_result():
    ds = law_dataset(0, mu_noise=0.01)
    fit = gl.fit_friction(ds, "jop")
    I = np.geomspace(1e-4, 1, 7)
    np.testing.assert_allclose(
        evaluate(fit, I),
        evaluate("jop", I, {p: float(fit["value"].sel(param=p)) for p in ("mu1", "mu2", "I0")}),
    )


def test_evaluate_errors():
    with pytest.raises(
        ValueError, match=r"law 'jop' needs parameters \['mu1', 'mu2', 'I0'\].*missing \['I0'\]"
    ):
        evaluate("jop", [0.1], {"mu1": 0.3, "mu2": 0.6})
    with pytest.raises(ValueError, match=r"needs 2 parameters \['mu_min', 'b'\]; got 3"):
        evaluate("linear", [0.1], [1, 2, 3])
    with pytest.raises(ValueError, match=r"unknown packing law 'jop'.*pass kind='friction'"):
        evaluate("jop", [0.1], [1, 2, 3], kind="packing")
    with pytest.raises(ValueError, match=r"kind must be 'friction' or 'packing'; got 'stress'"):
        gl.law_names("stress")
    with pytest.raises(ValueError, match=r"pass params="):
        evaluate("jop", [0.1])


def test_literature_file_is_consistent():
    raw = json.loads(resources.files("granflow.laws").joinpath("literature.json").read_text())
    for kind, laws in (("friction", FRICTION_LAWS), ("packing", PACKING_LAWS)):
        for name, entries in raw[kind].items():
            law = laws[name]
            for e in entries:
                assert e["source"] in raw["sources"], e["source"]
                assert set(e["params"]) == set(law.params), (name, e["params"])
                if kind == "friction":
                    assert e["norm"] in ("jop", "frobenius")
                # every constant was read in the reference's text, and the entry says where
                assert e.get("checked"), (name, e["source"])
                if any(isinstance(v, dict) for v in e.get("stderr", {}).values()):
                    assert "error in mu" in e["stderr_reading"], (name, e["source"])
    for key, src in raw["sources"].items():
        assert src["citation"] and src["short"], key
    assert set(gl.citations()) == set(raw["sources"])


def test_literature_values_as_published():
    jop = gl.literature("jop")
    row = jop.sel(source="jop_2005")
    np.testing.assert_allclose(
        row["value"].values, [np.tan(np.radians(20.9)), np.tan(np.radians(32.76)), 0.279]
    )
    # the reference's fit is printed in |tau| / p: in Jop's norm it is sqrt2 smaller, I0 unchanged
    ref_f = gl.literature("jop", norm="frobenius").sel(source="reference_2017")["value"].values
    ref_j = jop.sel(source="reference_2017")["value"].values
    np.testing.assert_allclose(ref_f, [np.tan(np.radians(24.4)), np.tan(np.radians(51.6)), 0.261])
    np.testing.assert_allclose(ref_j, ref_f * [2**-0.5, 2**-0.5, 1.0])
    hat = gl.literature("power", "packing").sel(source="hatano_2007")
    assert np.isnan(float(hat["value"].sel(param="phi_max")))
    assert (
        float(hat["value"].sel(param="c")) == 0.56 and float(hat["stderr"].sel(param="c")) == 0.02
    )
    # '± tan(1.8°)' is read as an error in μ of tan(1.8°), not as 1.8° in the angle
    ref_se = gl.literature("jop", norm="frobenius").sel(source="reference_2017")["stderr"]
    assert float(ref_se.sel(param="mu2")) == pytest.approx(np.tan(np.radians(1.8)), rel=1e-12)
    tab = gl.literature("loglinear")
    assert float(tab["rmse"].sel(source="reference_2017")) == pytest.approx(0.0609 / np.sqrt(2))


def test_compare_with_literature():
    lit = gl.literature("jop").sel(source="jop_2005")["value"].values
    rng = np.random.default_rng(0)
    I = 10 ** rng.uniform(-4, 0, 400)
    mu = evaluate("jop", I, lit) + 0.01 * rng.normal(size=I.size)
    fit = gl.fit_law("jop", I, mu)
    fit.attrs["norm"] = "jop"
    cmp = gl.compare_with_literature(fit)
    row = cmp.sel(source="jop_2005")
    assert bool(row["within_ci"].all())
    assert np.all(np.abs(row["z"].values) < 3)
    # the published law on these bins has RMSE ~ the noise, the reference's fit does not
    assert float(row["rmse_on_data"]) == pytest.approx(0.01, rel=0.15)
    assert float(cmp["rmse_on_data"].sel(source="reference_2017")) > 0.05
    text = gl.format_literature_comparison(cmp)
    assert "Jop et al. (2005)" in text and "in CI" in text and "z = " in text
    with pytest.raises(ValueError, match=r"pass a fit result"):
        gl.compare_with_literature(lit)
