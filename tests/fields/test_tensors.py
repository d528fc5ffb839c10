"""Principal decompositions, coaxiality and colinearity measures (granflow.fields._tensors).

Analytic answers (rotated diagonal tensors), a naive eigen-solver reference, and property
tests (hypothesis) for scale invariance and rotation equivariance.
"""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from hypothesis import given, settings
from hypothesis import strategies as st

import granflow.fields as gff

AX = ["x", "y", "z"]


def labelled(m, units="Pa", lead=("n",)):
    m = np.asarray(m, dtype=float)
    dims = tuple(lead[: m.ndim - 2]) + ("i", "j")
    return xr.DataArray(m, dims=dims, coords={"i": AX, "j": AX}, attrs={"units": units})


def rot_xz(phi_deg):
    """Rotation by phi in the (x, z) plane, from +x towards +z (y fixed)."""
    p = np.radians(np.asarray(phi_deg, dtype=float))
    c, s = np.cos(p), np.sin(p)
    R = np.zeros(p.shape + (3, 3))
    R[..., 0, 0] = c
    R[..., 0, 2] = -s
    R[..., 2, 0] = s
    R[..., 2, 2] = c
    R[..., 1, 1] = 1.0
    return R


def rotated_diag(a, alpha_deg, yy=0.0):
    """R(alpha) diag(a, yy, -a) R(alpha)^T (in-plane values a and -a)."""
    a = np.asarray(a, dtype=float)
    R = rot_xz(alpha_deg)
    Dg = np.zeros(np.broadcast(a, np.asarray(alpha_deg)).shape + (3, 3))
    Dg[..., 0, 0] = a
    Dg[..., 2, 2] = -a
    Dg[..., 1, 1] = yy
    return R @ Dg @ np.swapaxes(R, -1, -2)


def folded(d):
    d = np.abs(d) % 90.0
    return np.minimum(d, 90.0 - d)


def naive_theta(t, d):
    """Brute force: eigenvectors by np.linalg.eig, min angle over the 4 pairs of lines."""
    out = []
    for A, B in zip(t, d):
        A2 = A[np.ix_([0, 2], [0, 2])]
        B2 = B[np.ix_([0, 2], [0, 2])]
        _, va = np.linalg.eig(0.5 * (A2 + A2.T))
        _, vb = np.linalg.eig(0.5 * (B2 + B2.T))
        best = 90.0
        for p in range(2):
            for q in range(2):
                cosang = min(1.0, abs(float(va[:, p] @ vb[:, q])))
                best = min(best, np.degrees(np.arccos(cosang)))
        out.append(best)
    return np.array(out)


# ------------------------------------------------------------------ issue test 2
def test_coaxiality_of_rotated_diagonals_is_folded_angle_difference():
    rng = np.random.default_rng(42)
    n = 2000
    alpha = rng.uniform(-180, 180, n)
    beta = rng.uniform(-180, 180, n)
    a = rng.uniform(-10, 10, n)
    b = rng.uniform(-10, 10, n)
    tau = labelled(rotated_diag(a, alpha))
    D = labelled(rotated_diag(b, beta), units="s-1")
    theta = gff.coaxiality(tau, D)
    # closed form vs arithmetic on angles: only rounding (1e-12 deg) separates them
    np.testing.assert_allclose(theta.values, folded(alpha - beta), atol=1e-9)
    assert theta.dims == ("n",)
    assert theta.attrs["units"] == "degree" and theta.attrs["long_name"]
    assert np.nanmin(theta.values) >= 0.0 and np.nanmax(theta.values) <= 45.0


def test_coaxiality_nan_when_a_or_b_zero():
    alpha = np.array([10.0, 20.0, 30.0, 40.0])
    a = np.array([0.0, 1.0, 0.0, 2.0])
    b = np.array([1.0, 0.0, 0.0, 3.0])
    theta = gff.coaxiality(labelled(rotated_diag(a, alpha)), labelled(rotated_diag(b, -alpha)))
    assert np.isnan(theta.values[:3]).all()
    assert theta.values[3] == pytest.approx(10.0, abs=1e-9)  # |40 - (-40)| = 80 -> 10


def test_coaxiality_matches_naive_eigensolver_on_general_tensors():
    rng = np.random.default_rng(1)
    t = rng.normal(size=(300, 3, 3))
    d = rng.normal(size=(300, 3, 3))
    theta = gff.coaxiality(labelled(t), labelled(d))
    # eig of 2x2 is accurate to ~1e-15 relative; arccos near 1 loses half the digits
    np.testing.assert_allclose(theta.values, naive_theta(t, d), atol=1e-6)


def test_dask_backed_equals_numpy_backed_and_stays_lazy():
    rng = np.random.default_rng(3)
    t = labelled(rng.normal(size=(64, 3, 3)))
    d = labelled(rng.normal(size=(64, 3, 3)))
    eager = gff.tensor_measures(t, d)
    lazy = gff.tensor_measures(t.chunk(n=16), d.chunk(n=16))
    for name in eager.data_vars:
        assert lazy[name].chunks is not None, name
        np.testing.assert_array_equal(lazy[name].values, eager[name].values)
    both = xr.Dataset({"shear_stress": t, "strain_rate": d})
    np.testing.assert_array_equal(
        gff.tensor_measures(both)["coaxiality"].values, eager["coaxiality"].values
    )
    with pytest.raises(ValueError, match=r"the Dataset lacks \['strain_rate'\]"):
        gff.tensor_measures(both.drop_vars("strain_rate"))
    p_eager = gff.principal(t, plane=None)
    p_lazy = gff.principal(t.chunk(n=16), plane=None)
    assert p_lazy["value"].chunks is not None
    np.testing.assert_array_equal(p_lazy["value"].values, p_eager["value"].values)


def test_signed_major_axis_angle():
    tau = labelled(rotated_diag(np.array([2.0, 2.0, 1.0]), np.array([30.0, -80.0, 0.0])))
    D = labelled(rotated_diag(np.array([1.0, 1.0, -1.0]), np.array([10.0, 80.0, 0.0])))
    s = gff.major_axis_angle(tau, D)
    # 30 - 10 = 20; -80 - 80 = -160 = 20 (mod 180); major axis of D (b < 0) is at 90: -90 -> 90
    np.testing.assert_allclose(s.values, [20.0, 20.0, 90.0], atol=1e-9)
    np.testing.assert_allclose(gff.coaxiality(tau, D).values, folded(s.values), atol=1e-12)


# ------------------------------------------------------------------ principal
def test_principal_plane_analytic():
    # [[3, 1], [1, 1]] in (x, z): values 2 +- sqrt2, major direction at 22.5 deg
    m = np.zeros((3, 3))
    m[0, 0], m[2, 2], m[0, 2], m[2, 0] = 3.0, 1.0, 1.0, 1.0
    m[1, 1] = 7.0  # ignored in the plane
    p = gff.principal(labelled(m, lead=()))
    np.testing.assert_allclose(p["value"].values, [2 + np.sqrt(2), 2 - np.sqrt(2)], rtol=1e-14)
    assert float(p["angle"]) == pytest.approx(22.5, abs=1e-12)
    e1 = p["direction"].sel(k=1).values
    np.testing.assert_allclose(e1, [np.cos(np.pi / 8), np.sin(np.pi / 8)], rtol=1e-14)
    assert p["value"].attrs["units"] == "Pa" and p["direction"].dims == ("i", "k")
    assert list(p["direction"].i.values) == ["x", "z"]
    assert float(p["uniqueness"]) == pytest.approx(np.sqrt(2) / 2, rel=1e-14)


def test_principal_3d_reconstructs_and_sorts():
    rng = np.random.default_rng(5)
    t = rng.normal(size=(200, 3, 3))
    sym = 0.5 * (t + np.swapaxes(t, -1, -2))
    p = gff.principal(labelled(t), plane=None)
    w = p["value"].values
    v = p["direction"].transpose("n", "i", "k").values
    assert np.all(np.diff(w, axis=-1) <= 0)
    recon = v @ (w[..., None] * np.swapaxes(v, -1, -2))
    np.testing.assert_allclose(recon, sym, atol=1e-12)
    np.testing.assert_allclose(
        np.swapaxes(v, -1, -2) @ v, np.broadcast_to(np.eye(3), v.shape), atol=1e-12
    )
    # independent check of the values
    np.testing.assert_allclose(w, np.sort(np.linalg.eigvalsh(sym))[:, ::-1], atol=1e-12)
    # the discarded antisymmetric part is reported
    skew = 0.5 * (t - np.swapaxes(t, -1, -2))
    expect = np.linalg.norm(skew, axis=(-2, -1)) / np.linalg.norm(t, axis=(-2, -1))
    np.testing.assert_allclose(p["asymmetry"].values, expect, rtol=1e-12)


def test_principal_3d_repeated_values_give_nan_directions_only_there():
    m = np.diag([1.0, 1.0, -2.0])
    p = gff.principal(labelled(m, lead=()), plane=None)
    d = p["direction"].values
    assert np.isnan(d[:, 0]).all() and np.isnan(d[:, 1]).all()
    np.testing.assert_allclose(d[:, 2], [0, 0, 1])
    np.testing.assert_allclose(p["value"].values, [1, 1, -2])


def test_undefined_cases_are_nan():
    zero = np.zeros((3, 3))
    iso = np.eye(3) * 5.0
    nan = np.full((3, 3), np.nan)
    near = np.diag([1.0, 0.0, 1.0 - 1e-9])  # uniqueness 5e-10 < 1e-6
    ok = rotated_diag(1.0, 10.0)
    t = labelled(np.stack([zero, iso, nan, near, ok]))
    D = labelled(np.stack([ok, ok, ok, ok, ok]))
    theta = gff.coaxiality(t, D)
    assert np.isnan(theta.values[:4]).all() and theta.values[4] == pytest.approx(0.0, abs=1e-12)
    # symmetric roles
    assert np.isnan(gff.coaxiality(D, t).values[:4]).all()
    u = gff.uniqueness(t).values
    assert np.isnan(u[0]) and u[1] == 0.0 and np.isnan(u[2]) and u[4] == 1.0
    p = gff.principal(t)
    assert np.isnan(p["angle"].values[:4]).all()
    p3 = gff.principal(t, plane=None)
    assert np.isnan(p3["direction"].values[[0, 1, 2]]).all()
    assert np.isnan(p3["value"].values[2]).all()
    # the tolerance is a parameter: a loose tol masks a weakly unique tensor
    weak = labelled(np.stack([np.diag([1.0, 0.0, 0.9])]))
    assert np.isfinite(gff.coaxiality(weak, D[:1]).values[0])
    assert np.isnan(gff.coaxiality(weak, D[:1], tol=0.1).values[0])


def test_deviatoric_leaves_angles_but_changes_uniqueness_and_ratios():
    rng = np.random.default_rng(11)
    t = rng.normal(size=(50, 3, 3))
    d = rng.normal(size=(50, 3, 3)) + 3.0 * np.eye(3)  # strongly compressible
    tau, D = labelled(t), labelled(d, units="s-1")
    np.testing.assert_allclose(
        gff.coaxiality(tau, D, deviatoric=True).values, gff.coaxiality(tau, D).values, atol=1e-9
    )
    u_full = gff.uniqueness(D).values
    u_dev = gff.uniqueness(D, deviatoric=True).values
    assert np.mean(np.abs(u_full - u_dev)) > 0.1
    # deviator: in-plane values shift by tr/3, so the ratios follow analytically
    tr = np.trace(d, axis1=1, axis2=2)
    r_full = gff.colinearity(tau, D)
    r_dev = gff.colinearity(tau, D, deviatoric=True)
    ddev = d - tr[:, None, None] / 3.0 * np.eye(3)
    np.testing.assert_allclose(r_dev.values, _paired_ratios(t, ddev), rtol=1e-10)
    assert not np.allclose(r_full.values, r_dev.values)


def _paired_ratios(t, d):
    """zeta/delta with each D direction paired to the tau value whose eigenvector is closer
    (numpy eigh of the symmetrised (x, z) blocks, independent of the closed forms)."""
    t, d = np.asarray(t, float), np.asarray(d, float)
    out = []
    for T, Dm in zip(t.reshape(-1, 3, 3), d.reshape(-1, 3, 3)):
        wt, vt = np.linalg.eigh(0.5 * (T + T.T)[np.ix_([0, 2], [0, 2])])
        wd, vd = np.linalg.eigh(0.5 * (Dm + Dm.T)[np.ix_([0, 2], [0, 2])])
        wt, vt, wd, vd = wt[::-1], vt[:, ::-1], wd[::-1], vd[:, ::-1]  # major first
        closer = np.abs(vd.T @ vt).argmax(axis=1)  # for each D direction, the tau one
        out.append(wt[closer] / wd)
    return np.array(out).reshape(t.shape[:-2] + (2,))


def test_colinearity_of_proportional_tensors_and_units():
    rng = np.random.default_rng(2)
    d = rng.normal(size=(40, 3, 3))
    c = rng.uniform(0.1, 10.0, size=40)
    r = gff.colinearity(labelled(c[:, None, None] * d), labelled(d, units="s-1"))
    np.testing.assert_allclose(r.values, np.stack([c, c], axis=-1), rtol=1e-10)
    assert r.attrs["units"] == "Pa s" and list(r.k.values) == [1, 2]


def test_compressibility_analytic():
    # D = e I + g (e_x e_z + e_z e_x): |D_vol| = sqrt3 |e|, |D_dev| = sqrt2 |g|
    e, g = 0.3, 2.0
    m = e * np.eye(3)
    m[0, 2] = m[2, 0] = g
    c = gff.compressibility(labelled(m, units="s-1", lead=()))
    assert float(c) == pytest.approx(np.sqrt(3) * e / (np.sqrt(2) * g), rel=1e-14)
    pure = gff.compressibility(labelled(np.stack([np.eye(3), np.zeros((3, 3))])))
    assert np.isnan(pure.values).all()


# ------------------------------------------------------------------ properties
_angle = st.floats(-180, 180, allow_nan=False)
_val = st.floats(0.05, 10, allow_nan=False)
_sign = st.sampled_from([-1.0, 1.0])
_exp = st.integers(-12, 12)


def _general(alpha, l1, l2, yy, off):
    """A symmetric tensor with in-plane eigenvalues l1, l2 at angle alpha, plus y coupling."""
    R = rot_xz(alpha)
    m = np.diag([l1, yy, l2]).astype(float)
    m = R @ m @ R.T
    m[0, 1] = m[1, 0] = off
    return m


@settings(max_examples=60, deadline=None)
@given(_angle, _angle, _val, _val, _sign, _sign, _exp, _exp)
def test_scale_invariance(alpha, beta, a, b, sa, sb, ea, eb):
    ta = _general(alpha, a, -0.3 * a, 0.1, 0.2)
    db = _general(beta, b, -0.7 * b, -0.2, 0.0)
    ka, kb = sa * 10.0**ea, sb * 10.0**eb
    base = gff.tensor_measures(labelled(ta, lead=()), labelled(db, lead=()))
    scaled = gff.tensor_measures(labelled(ka * ta, lead=()), labelled(kb * db, lead=()))
    assert float(scaled["coaxiality"]) == pytest.approx(float(base["coaxiality"]), abs=1e-9)
    assert float(scaled["stress_uniqueness"]) == pytest.approx(
        float(base["stress_uniqueness"]), rel=1e-12
    )
    assert float(scaled["compressibility"]) == pytest.approx(
        float(base["compressibility"]), rel=1e-12
    )
    # a negative factor swaps major and minor: the signed angle moves by 90 deg
    s0, s1 = float(base["major_axis_angle"]), float(scaled["major_axis_angle"])
    shift = 0.0 if sa == sb else 90.0
    d = (s1 - s0 - shift) % 180.0
    assert min(d, 180.0 - d) < 1e-9
    # ratios scale by ka/kb; values pair by direction, so only a negative factor on D
    # (which swaps D's major and minor) reorders them
    r0 = base["colinearity"].values
    r1 = scaled["colinearity"].values
    perm_b = [0, 1] if sb > 0 else [1, 0]
    np.testing.assert_allclose(r0, _paired_ratios(ta, db), rtol=1e-10)
    if abs(abs(s0) - 45.0) > 1e-6:  # exactly 45 deg apart the pairing is a tie
        np.testing.assert_allclose(r1, ka / kb * r0[perm_b], rtol=1e-10)


@settings(max_examples=60, deadline=None)
@given(_angle, _angle, _angle, _val, _val, _exp)
def test_rotation_equivariance(alpha, beta, phi, a, b, e):
    k = 10.0**e
    ta = k * _general(alpha, a, -0.5 * a, 0.3, 0.0)
    db = _general(beta, b, -b, 0.0, 0.0)
    R = rot_xz(phi)
    tr, dr = R @ ta @ R.T, R @ db @ R.T
    m0 = gff.tensor_measures(labelled(ta, lead=()), labelled(db, lead=()))
    m1 = gff.tensor_measures(labelled(tr, lead=()), labelled(dr, lead=()))
    for name in ("coaxiality", "major_axis_angle", "stress_uniqueness", "compressibility"):
        assert float(m1[name]) == pytest.approx(float(m0[name]), abs=1e-8), name
    np.testing.assert_allclose(m1["colinearity"].values, m0["colinearity"].values, rtol=1e-9)
    # in-plane principal angle turns with the rotation (lines: mod 180)
    p0, p1 = gff.principal(labelled(ta, lead=())), gff.principal(labelled(tr, lead=()))
    d = (float(p1["angle"]) - float(p0["angle"]) - phi) % 180.0
    assert min(d, 180.0 - d) < 1e-8
    np.testing.assert_allclose(p1["value"].values, p0["value"].values, rtol=1e-12, atol=1e-12 * k)
    # 3-D: values invariant, directions rotate (up to sign)
    q0, q1 = (
        gff.principal(labelled(ta, lead=()), plane=None),
        gff.principal(labelled(tr, lead=()), plane=None),
    )
    np.testing.assert_allclose(q1["value"].values, q0["value"].values, rtol=1e-10, atol=1e-10 * k)
    v0 = q0["direction"].transpose("i", "k").values
    v1 = q1["direction"].transpose("i", "k").values
    np.testing.assert_allclose(np.abs(np.sum((R @ v0) * v1, axis=0)), 1.0, atol=1e-8)


# ------------------------------------------------------------------ bad input
def test_error_messages_name_the_argument_and_the_fix():
    good = labelled(np.eye(3), lead=())
    with pytest.raises(
        TypeError, match=r"coaxiality: tau must be an xarray.DataArray.*got ndarray"
    ):
        gff.coaxiality(np.eye(3), good)
    bad_dims = xr.DataArray(np.zeros((2, 3)), dims=("x", "z"))
    with pytest.raises(
        ValueError, match=r"coaxiality: D must have tensor dims 'i' and 'j'.*missing \['i', 'j'\]"
    ):
        gff.coaxiality(good, bad_dims)
    no_coords = xr.DataArray(np.eye(3), dims=("i", "j"))
    with pytest.raises(ValueError, match=r"without coordinate labels.*assign_coords"):
        gff.principal(no_coords)
    xy_only = xr.DataArray(np.eye(2), dims=("i", "j"), coords={"i": ["x", "y"], "j": ["x", "y"]})
    with pytest.raises(ValueError, match=r"must contain \['x', 'z'\].*missing \['z'\]"):
        gff.principal(xy_only)
    with pytest.raises(ValueError, match=r"plane must be 'xz'.*got 'xy'"):
        gff.principal(good, plane="xy")
    with pytest.raises(ValueError, match=r"tol is a relative tolerance in \[0, 1\); got 2.0"):
        gff.coaxiality(good, good, tol=2.0)
    plane_only = xr.DataArray(np.eye(2), dims=("i", "j"), coords={"i": ["x", "z"], "j": ["x", "z"]})
    with pytest.raises(
        ValueError, match=r"compressibility: D coordinate 'i' must contain \['x', 'y', 'z'\]"
    ):
        gff.compressibility(plane_only)


@settings(max_examples=40, deadline=None)
@given(_angle, _angle, _val, _val, st.floats(-0.9, 0.9), st.floats(-0.9, 0.9))
def test_symmetry_of_the_measures(alpha, beta, a, b, ra, rb):
    """theta(tau, D) = theta(D, tau) in [0, 45]; the signed angle changes sign (mod 180)."""
    ta = labelled(_general(alpha, a, ra * a, 0.0, 0.0), lead=())
    db = labelled(_general(beta, b, rb * b, 0.0, 0.0), lead=())
    t1, t2 = float(gff.coaxiality(ta, db)), float(gff.coaxiality(db, ta))
    assert t1 == pytest.approx(t2, abs=1e-12) and 0.0 <= t1 <= 45.0
    s1, s2 = float(gff.major_axis_angle(ta, db)), float(gff.major_axis_angle(db, ta))
    d = (s1 + s2) % 180.0
    assert min(d, 180.0 - d) < 1e-9
