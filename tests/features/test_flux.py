"""Rising flux through the centre of circulation on the synthetic drum.

Truth: along the line u = 0 the rising layer is ``h_u = (1 - k)(R - c)`` thick with
``v_t = Omega (n - n_E)`` (linear, zero at the centre of circulation), so
``Q_u = Omega h_u^2 / (2 d sqrt(g d))``, equal to the falling flux ``gdot h_0^2 / 2``
(the steady state of the fixture). The tolerance, 2 %, covers the centre of circulation's
offset (< 0.6 bin on a 60-95 mm layer, entering squared) and the wall band without data.
"""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from _drum_fields import drum

import granflow.features as feat
from granflow.features import FeatureError


@pytest.mark.parametrize("ratio", [1.0, 4.0, 9.0])
def test_rising_flux_as_built_and_balanced(ratio):
    ds, tr = drum(ratio=ratio)
    rf = feat.rising_flux(ds, free=feat.free_surface(ds, method="packing"))
    assert float(rf.rising_flux) == pytest.approx(tr.rising_flux, rel=0.02)
    assert float(rf.falling_flux) == pytest.approx(float(rf.rising_flux), rel=0.02)
    # the default (occupied-bin) free surface sits up to half a bin off: the falling layer
    # of 30-60 mm is then measured within 6 %; the rising side does not depend on it
    rf_occ = feat.rising_flux(ds)
    assert float(rf_occ.falling_flux) == pytest.approx(float(rf.falling_flux), rel=0.06)
    assert float(rf_occ.rising_flux) == pytest.approx(tr.rising_flux, rel=0.02)
    assert float(rf.rising_thickness) == pytest.approx(tr.h_rising, abs=0.6 * 7.5e-3)
    # the line is perpendicular to the free surface, pointing down into the bed
    np.testing.assert_allclose([float(rf.normal_x), float(rf.normal_z)], -tr.nrm, atol=0.02)
    assert 0.9 < float(rf.coverage_rising) < 1.0 and float(rf.coverage_falling) == 1.0
    assert rf["rising_flux"].attrs["units"] == "1"


def test_rising_flux_mirrors_and_scales_with_speed():
    a = feat.rising_flux(drum(rpm=35)[0])
    b = feat.rising_flux(drum(rpm=35, mirror=True)[0])
    c = feat.rising_flux(drum(rpm=70)[0])
    assert float(b.rising_flux) == pytest.approx(float(a.rising_flux), rel=1e-9)
    # every velocity doubles, the geometry stays: Q_u doubles exactly
    assert float(c.rising_flux) == pytest.approx(2 * float(a.rising_flux), rel=1e-9)


def test_rising_flux_errors():
    ds, _ = drum()
    with pytest.raises(FeatureError, match="normal_to must be 'free' or 'equilibrium'"):
        feat.rising_flux(ds, normal_to="wall")
    nan_centre = xr.Dataset({"x": ((), np.nan), "z": ((), np.nan)})
    with pytest.raises(FeatureError, match="centre of circulation is undefined"):
        feat.rising_flux(ds, centre=nan_centre)
    far = xr.Dataset({"x": ((), 1.0), "z": ((), 0.0)})
    with pytest.raises(FeatureError, match="lies outside the drum"):
        feat.rising_flux(ds, centre=far)
