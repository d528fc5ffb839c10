"""Edge cases and the NaN rules of the contract (issue 3, test 6), absent moments, dask.

The contract: empty bins have NaN velocity and regression fields and zero density,
packing fraction and kinetic stress; bins with fewer than min_count particles or
degenerate (collinear, coplanar) positions have NaN regression fields; p <= 0 gives NaN
inertial number and friction. No numpy warning or exception escapes.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import xarray as xr

from granflow.fields import FIELD_ATTRS, Grid, derive, frame_moments, moments_to_dataset, pool


def _ds(grid, pos, vel, rad=None, mass=None, pairs=None, force=None, branch=None, attrs=None):
    mass = np.ones(len(pos)) if mass is None else mass
    m = frame_moments(grid, pos, vel, rad, mass, pairs, force, branch)
    return moments_to_dataset([m], grid, [0.0], [0], attrs=attrs)


GRID = Grid(np.array([0.0, 1.0, 2.0, 3.0]), np.array([0.0, 1.0]), 1.0)


def _scene():
    rng = np.random.default_rng(0)
    # bin 0: empty; bin 1: one particle; bin 2: 6 collinear particles
    one = np.array([[1.5, 0.5, 0.5]])
    t = rng.uniform(0.1, 0.9, 6)
    line = np.c_[2.0 + t, 0.2 + 0.5 * t, 0.1 + 0.8 * t]
    pos = np.r_[one, line]
    vel = rng.normal(size=(7, 3))
    pairs = np.array([[1, 2], [2, 3]])
    force = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return pos, vel, pairs, force


def test_empty_one_particle_and_collinear_bins_follow_the_nan_rules():
    pos, vel, pairs, force = _scene()
    ds = _ds(
        GRID,
        pos,
        vel,
        np.full(7, 0.05),
        None,
        pairs,
        force,
        pos[pairs[:, 0]] - pos[pairs[:, 1]],
        attrs={"bead_diameter": 0.1, "particle_density": 2500.0},
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning from numpy may escape
        f = derive(ds).isel(time=0, z=0)
    assert f["bead_count"].values.tolist() == [0, 1, 6]
    # empty bin
    assert f.density.values[0] == 0.0 and f.packing_fraction.values[0] == 0.0
    assert np.isnan(f.velocity.values[0]).all()
    np.testing.assert_array_equal(f.stress_kinetic.values[0], 0.0)
    # one particle: its velocity, no fluctuation, no gradient
    np.testing.assert_allclose(f.velocity.values[1], vel[0])
    np.testing.assert_allclose(f.stress_kinetic.values[1], 0.0, atol=1e-15)
    for name in ("velocity_gradient", "velocity_gradient_stderr", "strain_rate"):
        assert np.isnan(f[name].values[:2]).all(), name
    for name in ("divergence", "shear_rate", "inertial_number"):
        assert np.isnan(f[name].values[:2]).all(), name
    # collinear: 6 points is enough by count but the positions span a line only
    assert np.isnan(f.velocity_gradient.values[2]).all()
    assert np.isnan(f.inertial_number.values[2])
    assert np.isfinite(f.velocity.values[2]).all()


def test_componentwise_on_a_line_defines_what_the_data_define():
    """Collinear points do have spread along every axis the line is not normal to, so
    each 1-D regression is defined; a flat set (all at one z) has NaN in column z only."""
    pos, vel, *_ = _scene()
    flat = pos.copy()
    flat[1:, 2] = 0.5
    f = derive(_ds(GRID, flat, vel), method="componentwise").isel(time=0, z=0)
    L = f.velocity_gradient.values[2]
    assert np.isnan(L[:, 2]).all() and np.isfinite(L[:, :2]).all()


def test_min_count_sets_the_regression_threshold():
    rng = np.random.default_rng(1)
    pos = np.c_[rng.uniform(0, 1, 10), rng.uniform(0, 1, 10), rng.uniform(0, 1, 10)]
    vel = pos @ np.diag([1.0, 2.0, 3.0])
    grid = Grid([0.0, 1.0], [0.0, 1.0], 1.0)
    ds = _ds(grid, pos, vel)
    assert np.isfinite(derive(ds, min_count=10).velocity_gradient.values).all()
    assert np.isnan(derive(ds, min_count=11).velocity_gradient.values).all()
    # 4 points: L defined (exact), no residual dof so no standard error
    f4 = derive(_ds(grid, pos[:4], vel[:4]))
    np.testing.assert_allclose(
        f4.velocity_gradient.values[0, 0, 0], np.diag([1.0, 2.0, 3.0]), atol=1e-9
    )
    assert np.isnan(f4.velocity_gradient_stderr.values).all()


def test_non_positive_pressure_gives_nan_inertial_number_and_friction():
    """A bin under tension (contacts pulling, f opposite to the branch) has p < 0; a bin
    with no stress has p = 0: both NaN for I and μ, finite pressure."""
    rng = np.random.default_rng(2)
    grid = Grid([0.0, 1.0, 2.0, 3.0], [0.0, 1.0], 1.0)
    pos = np.r_[
        np.c_[rng.uniform(0.1, 0.9, 8), rng.uniform(0, 1, 8), rng.uniform(0.1, 0.9, 8)],
        np.c_[rng.uniform(1.1, 1.9, 8), rng.uniform(0, 1, 8), rng.uniform(0.1, 0.9, 8)],
        np.c_[rng.uniform(2.1, 2.9, 8), rng.uniform(0, 1, 8), rng.uniform(0.1, 0.9, 8)],
    ]
    vel = np.c_[pos[:, 2], np.zeros(24), np.zeros(24)]  # a shear in bins 0, 1
    vel[16:] = 0.0  # bin 2 at rest and without contacts: zero stress, p = 0
    pairs = np.array([[0, 1], [8, 9]])
    br = pos[pairs[:, 0]] - pos[pairs[:, 1]]
    force = np.array([-1e3 * br[0], 1e3 * br[1]])  # bin 0 tension, bin 1 compression
    ds = _ds(
        grid,
        pos,
        vel,
        pairs=pairs,
        force=force,
        branch=br,
        attrs={"bead_diameter": 0.01, "particle_density": 2500.0},
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        f = derive(ds).isel(time=0, z=0)
    p = f.pressure.values
    assert p[0] < 0 and p[1] > 0 and p[2] == 0
    assert np.isnan(f.inertial_number.values[[0, 2]]).all() and np.isfinite(
        f.inertial_number.values[1]
    )
    assert np.isnan(f.friction.values[[0, 2]]).all() and np.isfinite(f.friction.values[1])
    # the friction is Jop's |τ|_J / p
    tau = f.shear_stress.values[1]
    assert f.friction.values[1] == pytest.approx(np.sqrt((tau**2).sum() / 2) / p[1], rel=1e-12)


def test_absent_moments_make_absent_fields_with_notes():
    pos, vel, *_ = _scene()
    f = derive(_ds(GRID, pos, None), bead_diameter=0.1, particle_density=1.0)
    assert "stress_contact" not in f and "stress" not in f and "pressure" not in f
    assert "packing_fraction" not in f and "velocity" not in f and "velocity_gradient" not in f
    assert "density" in f and "bead_count" in f
    notes = f.attrs["notes"]
    assert "no contacts were stored" in notes and "not substituted" in notes
    assert "no particle radii" in notes and "no velocities" in notes
    # existing notes (from the reader) are kept
    ds = _ds(GRID, pos, vel, attrs={"notes": "reader: foreign file"})
    assert derive(ds).attrs["notes"].startswith("reader: foreign file\n")


def test_every_variable_has_units_and_long_name_and_contract_dims():
    pos, vel, pairs, force = _scene()
    ds = _ds(
        GRID,
        pos,
        vel,
        np.full(7, 0.05),
        None,
        pairs,
        force,
        None,
        attrs={"bead_diameter": 0.1, "particle_density": 2500.0},
    )
    f = derive(ds)
    for name, var in f.data_vars.items():
        assert "units" in var.attrs and "long_name" in var.attrs, name
    tensors = {
        "stress_kinetic",
        "stress_contact",
        "stress",
        "shear_stress",
        "velocity_gradient",
        "velocity_gradient_stderr",
        "strain_rate",
    }
    for name in FIELD_ATTRS:
        if name not in f:
            continue
        want = (
            ("time", "x", "z", "i", "j")
            if name in tensors
            else (("time", "x", "z", "i") if name == "velocity" else ("time", "x", "z"))
        )
        assert f[name].dims == want, name
    assert f["i"].values.tolist() == ["x", "y", "z"]
    assert f.inside.dtype == bool and f.time.attrs["units"] == "s"
    assert f.pressure.attrs["units"] == "Pa" and f.coaxiality.attrs["units"] == "degree"
    # derive never touches the attrs of its input's variables
    assert ds["moment_count"].attrs["long_name"].startswith("number of particle centres")


def test_bad_input_messages():
    with pytest.raises(ValueError, match=r"no moment_count variable"):
        derive(xr.Dataset())
    ds = _ds(GRID, *_scene()[:2])
    with pytest.raises(
        ValueError, match=r"method must be 'full' or 'componentwise'; received 'ols'"
    ):
        derive(ds, method="ols")
    with pytest.raises(ValueError, match=r"bead_diameter must be a positive number; received -1.0"):
        derive(ds, bead_diameter=-1.0)
    with pytest.raises(
        ValueError, match=r"position must have shape \(N, 3\); received shape \(4, 2\)"
    ):
        frame_moments(GRID, np.zeros((4, 2)), None, None, None)
    with pytest.raises(
        ValueError, match=r"velocity must have shape \(4, 3\); received shape \(3, 3\)"
    ):
        frame_moments(GRID, np.zeros((4, 3)), np.zeros((3, 3)), None, None)
    with pytest.raises(
        ValueError, match=r"moment 'count' has shape \(1, 2, 2\); expected \(1, 3, 1\)"
    ):
        moments_to_dataset({"count": np.zeros((1, 2, 2))}, GRID, [0.0], [0])
    with pytest.raises(ValueError, match=r"frame 1 has moments"):
        moments_to_dataset([{"count": np.zeros((3, 1))}, {}], GRID, [0.0, 1.0], [0, 1])


def test_dask_backed_derive_is_lazy_and_equal_to_numpy_with_leading_dims():
    rng = np.random.default_rng(5)
    grid = Grid(np.linspace(0, 1, 4), np.linspace(0, 1, 3), 1.0)
    frames = []
    for _ in range(4):
        pos = rng.uniform(0, 1, (200, 3))
        vel = rng.normal(size=(200, 3))
        pairs = np.c_[np.arange(199), np.arange(1, 200)]
        frames.append(
            frame_moments(
                grid,
                pos,
                vel,
                np.full(200, 0.02),
                np.ones(200),
                pairs,
                rng.normal(size=(199, 3)),
                None,
            )
        )
    ds = moments_to_dataset(
        frames,
        grid,
        np.arange(4.0),
        np.arange(4),
        attrs={"bead_diameter": 0.02, "particle_density": 1000.0},
    )
    # a leading "rpm" dim of two runs
    two = xr.concat(
        [ds, ds.isel(time=slice(None, None, -1)).assign_coords(time=ds.time, step=ds.step)],
        dim="rpm",
    ).assign_coords(rpm=[7, 14])
    eager = derive(two)
    lazy = derive(two.chunk({"time": 1}))
    assert lazy.pressure.chunks is not None  # still a dask array
    for name in eager.data_vars:
        np.testing.assert_allclose(
            lazy[name].values, eager[name].values, rtol=1e-13, equal_nan=True, err_msg=name
        )
    assert eager.velocity_gradient.dims == ("rpm", "time", "x", "z", "i", "j")
    # pooling a dask Dataset gives the numpy answer too
    np.testing.assert_allclose(
        pool(lazy, time=2).stress.values, pool(eager, time=2).stress.values, rtol=1e-13
    )


def test_flat_two_dimensional_set_gives_the_in_plane_gradient():
    """Every particle at one y (a 2-D set): y is no regressor, column y of L is NaN and
    the (x, z) columns are the exact in-plane least squares; a set on a line stays NaN."""
    rng = np.random.default_rng(6)
    grid = Grid([0.0, 1.0], [0.0, 1.0], 1.0)
    n = 30
    pos = np.c_[rng.uniform(0, 1, n), np.full(n, 0.25), rng.uniform(0, 1, n)]
    A = np.array([[0.3, 0.0, 2.0], [0.1, 0.0, -0.4], [-1.0, 0.0, -0.3]])
    vel = pos @ A.T + 0.01 * rng.normal(size=(n, 3))
    f = derive(_ds(grid, pos, vel)).isel(time=0, x=0, z=0)
    L = f.velocity_gradient.values
    assert np.isnan(L[:, 1]).all() and np.isnan(f.velocity_gradient_stderr.values[:, 1]).all()
    X = np.c_[np.ones(n), pos[:, 0], pos[:, 2]]
    coef, *_ = np.linalg.lstsq(X, vel, rcond=None)
    np.testing.assert_allclose(L[:, [0, 2]], coef[1:].T, rtol=1e-9, atol=1e-12)
    resid = vel - X @ coef
    se = np.sqrt((resid**2).sum(0)[:, None] / (n - 3) * np.diag(np.linalg.inv(X.T @ X))[None, 1:])
    np.testing.assert_allclose(f.velocity_gradient_stderr.values[:, [0, 2]], se, rtol=1e-6)
    line = pos.copy()
    line[:, 2] = 0.5 * line[:, 0]  # points on a line in the plane y = 0.25
    assert np.isnan(derive(_ds(grid, line, vel)).velocity_gradient.values).all()
