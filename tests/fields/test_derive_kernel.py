"""The compiled field algebra (granflow.fields._derive_kernels) against the numpy reference.

``_field_arrays`` (the kernel, what derive and granflow.open use) and
``_field_arrays_numpy`` (the numpy definitions, ``_fields_numpy`` and the tensor
kernels) must give the same fields, the same NaN pattern and values to round-off, for
every option, on random moments and on the edge cases: empty bins, one-, two- and
three-particle bins, a 2-D set (no spread in y), particles at rest (D = 0), tension
(p < 0), p = 0, and an isotropic stress (no principal directions).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from granflow.fields import Grid, frame_moments, stack_moments
from granflow.fields import _derive as D


def _frames(seed: int, n_frames: int = 3):
    g = Grid(np.linspace(0.0, 1.2, 7), np.linspace(0.0, 1.0, 6), 0.5)
    rng = np.random.default_rng(seed)
    frames = []
    for t in range(n_frames):
        n = 300
        x = np.c_[rng.uniform(0, 0.8, n), rng.uniform(0, 0.5, n), rng.uniform(0, 0.6, n)]
        # bin (4, *): a 2-D set (every y the same); bin (5, 3): one bead; (5, 4): two;
        # (4, 4): three; the rest of rows z > 0.6 empty
        flat = np.c_[rng.uniform(0.81, 0.99, 12), np.full(12, 0.25), rng.uniform(0, 0.6, 12)]
        few = np.array(
            [
                [1.1, 0.1, 0.7],
                [1.1, 0.2, 0.9],
                [1.15, 0.3, 0.85],
                [0.9, 0.1, 0.7],
                [0.95, 0.4, 0.75],
                [0.85, 0.2, 0.9],
            ]
        )
        x = np.concatenate([x, flat, few])
        n = len(x)
        lg = rng.normal(size=(3, 3))
        v = (x - 0.5) @ lg.T + 0.1 * rng.normal(size=(n, 3))
        if t == 1:
            v[:] = 0.0  # at rest: D = 0, kinetic stress 0
        mass = rng.uniform(0.5, 2.0, n)
        radius = rng.uniform(0.01, 0.05, n)
        m = rng.integers(0, n, size=(600, 2))
        m = m[m[:, 0] != m[:, 1]]
        force = rng.normal(size=(len(m), 3))
        if t == 2:
            force = -np.abs(force)  # mostly tension somewhere
        frames.append(
            frame_moments(g, x, v, radius, mass, m, force, x[m[:, 0]] - x[m[:, 1]], period=0.5)
        )
    return g, frames


def _edge_frame(g, frame):
    """Overwrite some bins: an isotropic stress with no fluctuation, a zero stress."""
    out = {k: np.array(v) for k, v in frame.items()}
    mass, mom = out["mass"], out["momentum"]
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(
            (mass > 0)[..., None, None],
            mom[..., :, None] * mom[..., None, :] / mass[..., None, None],
            0,
        )
    out["momentum_flux"][0, 0] = mean[0, 0]  # no fluctuation
    out["virial"][0, 0] = 3.0 * np.eye(3)  # isotropic: tau = 0, no directions
    out["momentum_flux"][1, 1] = mean[1, 1]
    out["virial"][1, 1] = 0.0  # p = 0 exactly
    out["virial"][2, 2] = np.diag([1.0, 2.0, 1.0])  # degenerate (x, z) pair
    return out


def _compare(moments, grid, **opts):
    o = dict(
        method="full",
        min_count=4,
        kinetic_stress="mean",
        shear_rate="in_plane",
        bead_diameter=0.003,
        particle_density=2500.0,
    )
    o.update(opts)
    have = set(moments)
    outputs, stress, regress = D._plan(
        have, o["bead_diameter"], o["particle_density"], o["kinetic_stress"], {}
    )
    names = ["count"] + [h for h in D._INPUT_ORDER if h in have]
    kw = dict(
        names=names,
        outputs=outputs,
        method=o["method"],
        min_count=o["min_count"],
        d=o["bead_diameter"],
        rho_p=o["particle_density"],
        kinetic_stress=o["kinetic_stress"],
        shear_rate=o["shear_rate"],
    )
    arrays = [moments[h] for h in names]
    vol = grid.bin_volume * moments["snapshots"]
    got = D._field_arrays(arrays, vol, outputs, kw, stress and regress)
    ref = D._field_arrays_numpy(arrays, vol, outputs, kw, stress and regress)
    assert list(got) == list(ref) or set(got) == set(ref)
    for name in ref:
        a, b = got[name][0], ref[name][0]
        assert got[name][1] == ref[name][1], name
        assert a.shape == b.shape, name
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        finite = np.isfinite(b)
        scale = float(np.abs(b[finite]).max(initial=0.0))
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-13 * scale, err_msg=name)
    return got


OPTIONS = [
    dict(zip(("method", "kinetic_stress", "shear_rate", "min_count"), combo))
    for combo in itertools.product(
        ("full", "componentwise"), ("mean", "regression"), ("in_plane", "full"), (4, 1)
    )
]


@pytest.mark.parametrize("opts", OPTIONS, ids=lambda o: "-".join(map(str, o.values())))
def test_kernel_matches_numpy_per_frame_and_pooled(opts):
    g, frames = _frames(0)
    frames[0] = _edge_frame(g, frames[0])
    stacked = stack_moments(frames)
    got = _compare(stacked, g, **opts)
    # the edge cases are there: NaN somewhere in each of these, finite elsewhere
    for name in ("velocity", "friction", "coaxiality", "velocity_gradient"):
        assert np.isnan(got[name][0]).any() and np.isfinite(got[name][0]).any(), name
    pooled = {k: v.sum(axis=0, keepdims=True) for k, v in stacked.items()}
    _compare(pooled, g, **opts)


def test_kernel_matches_numpy_without_contacts_or_radii_or_velocities():
    g, frames = _frames(1, 2)
    stacked = stack_moments(frames)
    no_virial = {k: v for k, v in stacked.items() if k != "virial"}
    _compare(no_virial, g)
    _compare(no_virial, g, kinetic_stress="regression")
    _compare({k: v for k, v in stacked.items() if k != "volume"}, g)
    _compare({k: v for k, v in no_virial.items() if k != "volume"}, g, bead_diameter=None)
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 0.6, (100, 3))
    bare = frame_moments(g, x, None, None, None)  # positions only: counts and no fields
    _compare(stack_moments([bare]), g)


def test_kernel_random_moments_with_leading_dims():
    """Arbitrary (not particle-consistent) moments on two leading dims."""
    g, frames = _frames(2, 4)
    stacked = stack_moments(frames)
    rng = np.random.default_rng(7)
    noisy = {}
    for k, v in stacked.items():
        v = np.asarray(v)
        if k in ("count", "snapshots", "mass", "volume"):
            noisy[k] = v.reshape((2, 2) + v.shape[1:])
        else:
            noisy[k] = (v * (1 + 0.1 * rng.normal(size=v.shape))).reshape((2, 2) + v.shape[1:])
    for opts in OPTIONS[:4]:
        _compare(noisy, g, **opts)
