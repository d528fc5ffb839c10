"""Ellipse fit (Halir & Flusser) and the dynamic angle of repose."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from _drum_fields import drum

import granflow.features as feat
from granflow.features import FeatureError


def _ellipse(a, b, ang_deg, cx, cz, t):
    ca, sa = np.cos(np.radians(ang_deg)), np.sin(np.radians(ang_deg))
    return (
        cx + a * np.cos(t) * ca - b * np.sin(t) * sa,
        cz + a * np.cos(t) * sa + b * np.sin(t) * ca,
    )


@pytest.mark.parametrize(
    "a,b,ang,cx,cz",
    [
        (0.2, 0.05, -28.0, 0.01, -0.03),
        (3.0, 2.0, 0.0, 0.0, 0.0),
        (1.0, 0.999, 60.0, -2.0, 5.0),  # nearly a circle
        (1e-3, 2e-4, 89.0, 1e3, -1e3),  # small ellipse far from the origin
        (5e2, 1e2, -89.5, 0.0, 1e2),
        (0.15, 0.0375, -30.0, -0.009, -0.0156),
    ],
)
def test_exact_points_give_the_ellipse_back_to_round_off(a, b, ang, cx, cz):
    for t in (
        np.linspace(0, 2 * np.pi, 40, endpoint=False),
        np.linspace(-0.1, np.pi + 0.1, 25),
    ):  # a half arc, as a surface gives
        x, z = _ellipse(a, b, ang, cx, cz, t)
        e = feat.fit_ellipse(x, z)
        scale = max(a, abs(cx), abs(cz))
        assert float(e.semi_major) == pytest.approx(a, rel=1e-8)
        assert float(e.semi_minor) == pytest.approx(b, rel=1e-8)
        assert abs(float(e.center_x) - cx) < 1e-9 * scale
        assert abs(float(e.center_z) - cz) < 1e-9 * scale
        # the major-axis angle is defined modulo 180 degrees
        dang = (float(e.angle) - ang + 90) % 180 - 90
        assert abs(dang) < 1e-6 * max(1.0, a / (a - b))
        assert float(e.rms_distance) < 1e-9 * a
        assert int(e.n) == t.size
        assert e["angle"].attrs["units"] == "degree" and e["semi_major"].attrs["units"] == "m"


def _skimage_fit(x, z):
    from skimage.measure import EllipseModel

    pts = np.stack([x, z], axis=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        if hasattr(EllipseModel, "from_estimate"):
            m = EllipseModel.from_estimate(pts)
            (xc, yc), (ra, rb), th = m.center, m.axis_lengths, m.theta
        else:  # older scikit-image
            m = EllipseModel()
            assert m.estimate(pts)
            xc, yc, ra, rb, th = m.params
    if rb > ra:
        ra, rb, th = rb, ra, th + np.pi / 2
    return xc, yc, ra, rb, np.degrees(th)


@pytest.mark.parametrize("seed", range(5))
def test_noisy_points_agree_with_scikit_image(seed):
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(0.5, 2.0), rng.uniform(0.1, 0.4)
    ang, cx, cz = rng.uniform(-90, 90), rng.normal(), rng.normal()
    t = rng.uniform(0, 2 * np.pi, 60)
    x, z = _ellipse(a, b, ang, cx, cz, t)
    x = x + 0.02 * rng.standard_normal(t.size)
    z = z + 0.02 * rng.standard_normal(t.size)
    e = feat.fit_ellipse(x, z)
    xc, yc, ra, rb, th = _skimage_fit(x, z)
    # the same estimator computed two ways: agreement to conditioning, far below the noise
    assert float(e.center_x) == pytest.approx(xc, abs=1e-7)
    assert float(e.center_z) == pytest.approx(yc, abs=1e-7)
    assert float(e.semi_major) == pytest.approx(ra, rel=1e-7)
    assert float(e.semi_minor) == pytest.approx(rb, rel=1e-7)
    assert abs((float(e.angle) - th + 90) % 180 - 90) < 1e-5


def test_degenerate_point_sets_raise_clear_errors():
    with pytest.raises(FeatureError, match="need at least 5 finite points.*received 4"):
        feat.fit_ellipse([0, 1, 2, 3], [0, 1, 0, 1])
    with pytest.raises(FeatureError, match="received 4"):  # NaN points are left out
        feat.fit_ellipse([0, 1, 2, 3, np.nan], [0, 1, 0, 1, 2])
    x = np.linspace(0, 1, 20)
    with pytest.raises(FeatureError, match="collinear"):
        feat.fit_ellipse(x, 2 * x + 1)
    rng = np.random.default_rng(0)
    with pytest.raises(FeatureError, match=r"\(nearly\) collinear.*singular-value ratio"):
        feat.fit_ellipse(x, 2 * x + 1e-9 * rng.standard_normal(x.size))
    with pytest.raises(FeatureError, match="differ in length"):
        feat.fit_ellipse([0, 1, 2], [0, 1])


def test_circle_has_no_major_axis_angle():
    t = np.linspace(0, 2 * np.pi, 30, endpoint=False)
    e = feat.fit_ellipse(2 + np.cos(t), np.sin(t))
    assert float(e.semi_major) == pytest.approx(1.0, rel=1e-9)
    assert np.isnan(float(e.angle))


@pytest.mark.parametrize("ratio,beta", [(9.0, 30.0), (1.0, 30.0), (9.0, 40.0)])
def test_dynamic_repose_of_the_synthetic_drum(ratio, beta):
    """The synthetic equilibrium surface is an arc of an ellipse whose semi-major axis lies
    at the repose angle (see _drum_fields): the fit gives beta back to within a degree,
    the bound set by the equilibrium surface's bin-resolution error (< 0.6 bin, systematic
    along the arc, over a 0.3 m chord: atan(2 * 0.6 * 7.5 mm / 300 mm) ~ 1.7 deg at worst)."""
    ds, tr = drum(ratio=ratio, beta_deg=beta)
    r = feat.dynamic_repose(feat.equilibrium_surface(ds))
    assert float(r.repose) == pytest.approx(beta, abs=1.0)
    assert float(r.angle) < 0  # falls towards +x
    assert float(r.semi_major) == pytest.approx(tr.R, rel=0.05)
    mirrored = feat.dynamic_repose(
        feat.equilibrium_surface(drum(ratio=ratio, beta_deg=beta, mirror=True)[0])
    )
    assert float(mirrored.repose) == pytest.approx(float(r.repose), abs=1e-6)
    assert float(mirrored.angle) == pytest.approx(-float(r.angle), abs=1e-6)
