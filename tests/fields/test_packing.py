"""Exact sphere ∩ bin volumes and the packing fraction (issue 3, test 2).

Tolerances: closed forms and the nested quadrature of naive.py agree to ~1e-15 r^3 (the
quadrature is run to epsrel 1e-13 on smooth integrands), so 1e-9 relative is the bar of
the issue with a wide margin; partition sums are compared at 1e-12 relative (a few
hundred terms of round-off each ~1e-16).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from granflow_fields_naive import sphere_prism_volume as quad_volume
from hypothesis import given, settings
from hypothesis import strategies as st

from granflow.fields import Grid, derive, frame_moments, moments_to_dataset
from granflow.fields._kernels import cap_volume, sphere_prism_volume, wedge_volume

BALL = 4.0 / 3.0 * math.pi


def test_sphere_wholly_inside_one_bin_is_the_ball():
    r = 0.3
    assert sphere_prism_volume(r, 0.1, -0.2, -1.0, 1.0, -1.0, 1.0) == pytest.approx(
        BALL * r**3, rel=1e-15
    )
    # touching a face from inside is still the whole ball
    assert sphere_prism_volume(r, 0.7, 0.0, -1.0, 1.0, -1.0, 1.0) == pytest.approx(
        BALL * r**3, rel=1e-15
    )


@pytest.mark.parametrize("h", [-0.9, -0.5, 0.0, 0.2, 0.75, 0.999])
def test_one_face_is_a_spherical_cap(h):
    """Ball cut by the face x = x1 at distance h from the centre: what stays is the ball
    minus the cap of height r - h, V = π (r+h)^2 (2r - h) / 3 (closed form)."""
    r = 1.0
    inside = math.pi * (r + h) ** 2 * (2 * r - h) / 3.0
    v = sphere_prism_volume(r, 0.0, 0.0, -5.0, h, -5.0, 5.0)
    assert v == pytest.approx(inside, rel=1e-12, abs=1e-15)
    assert v == pytest.approx(quad_volume(r, 0.0, 0.0, -5.0, h, -5.0, 5.0), rel=1e-9, abs=1e-12)


def test_cap_and_wedge_closed_forms():
    r = 1.3
    assert cap_volume(r, 0.0) == pytest.approx(BALL * r**3 / 2, rel=1e-15)
    assert cap_volume(r, -r) == pytest.approx(BALL * r**3, rel=1e-15)
    assert cap_volume(r, r) == 0.0
    assert wedge_volume(r, 0.0, 0.0) == pytest.approx(BALL * r**3 / 4, rel=1e-14)
    # b = 0 is half a cap; the formula is symmetric in (a, b)
    for a in (-1.0, -0.3, 0.0, 0.4, 1.2):
        assert wedge_volume(r, a, 0.0) == pytest.approx(cap_volume(r, a) / 2, rel=1e-12, abs=1e-15)
        assert wedge_volume(r, 0.37, a) == pytest.approx(
            wedge_volume(r, a, 0.37), rel=1e-12, abs=1e-15
        )
    # outside the disc a^2 + b^2 >= r^2 the quarter space misses the ball
    assert wedge_volume(r, 0.8 * r, 0.7 * r) == 0.0


@pytest.mark.parametrize(
    "cx, cz",
    [(0.8, 0.8), (0.95, 0.5), (0.5, 0.95), (0.99, 0.99), (0.3, 0.6), (1.2, 0.9), (0.9, 1.2)],
)
def test_two_faces_and_an_edge_against_quadrature(cx, cz):
    """Sphere of radius 0.5 near the corner (1, 1) of the bin [0, 1]^2: cut by two faces
    and the edge between them (and, for the last cases, mostly outside)."""
    r = 0.5
    v = sphere_prism_volume(r, cx, cz, 0.0, 1.0, 0.0, 1.0)
    q = quad_volume(r, cx, cz, 0.0, 1.0, 0.0, 1.0)
    assert v == pytest.approx(q, rel=1e-9, abs=1e-12 * r**3)
    assert 0 < v < BALL * r**3


def test_random_configurations_against_quadrature():
    rng = np.random.default_rng(7)
    for _ in range(60):
        r = rng.uniform(0.2, 1.0)
        cx, cz = rng.uniform(-1.5, 1.5, 2)
        x0, z0 = rng.uniform(-1.5, 0.5, 2)
        x1, z1 = x0 + rng.uniform(0.1, 2.5), z0 + rng.uniform(0.1, 2.5)
        v = sphere_prism_volume(r, cx, cz, x0, x1, z0, z1)
        assert v == pytest.approx(
            quad_volume(r, cx, cz, x0, x1, z0, z1), rel=1e-9, abs=1e-12 * r**3
        )


def test_packing_partition_invariant_random_packing():
    """Σ φ V_bin over a partition covering every sphere = Σ V_sphere (to round-off)."""
    rng = np.random.default_rng(3)
    n = 400
    grid = Grid(np.linspace(-0.05, 0.05, 14), np.linspace(-0.04, 0.06, 11), 0.02)
    r = rng.uniform(0.001, 0.006, n)
    pos = np.c_[rng.uniform(-0.04, 0.04, n), rng.uniform(0, 0.02, n), rng.uniform(-0.03, 0.05, n)]
    m = frame_moments(grid, pos, None, r, None)
    total = (BALL * r**3).sum()
    assert m["volume"].sum() == pytest.approx(total, rel=1e-12)
    ds = derive(moments_to_dataset([m], grid, [0.0], [0]))
    phi_v = (ds.packing_fraction * ds.bin_volume).sum().item()
    assert phi_v == pytest.approx(total, rel=1e-12)
    # every bin's overlap agrees with the quadrature reference for a few bins with cuts
    cut = np.argwhere(m["volume"] > 0)[:5]
    for i, j in cut:
        ref = sum(
            quad_volume(
                rk,
                px,
                pz,
                grid.x_edges[i],
                grid.x_edges[i + 1],
                grid.z_edges[j],
                grid.z_edges[j + 1],
            )
            for rk, (px, _, pz) in zip(r, pos)
            if abs(px - grid.x[i]) < rk + grid.dx[i] and abs(pz - grid.z[j]) < rk + grid.dz[j]
        )
        assert m["volume"][i, j] == pytest.approx(ref, rel=1e-9, abs=1e-20)


@settings(max_examples=60, deadline=None)
@given(
    cx=st.floats(-1.0, 1.0),
    cz=st.floats(-1.0, 1.0),
    r=st.floats(0.01, 0.9),
    nx=st.integers(1, 6),
    nz=st.integers(1, 6),
)
def test_hypothesis_any_sphere_on_any_grid_sums_to_the_ball(cx, cz, r, nx, nz):
    """A sphere inside the grid's outer box splits over the bins into exactly its volume,
    and every bin's share is within [0, ball]."""
    edges_x = np.linspace(-2.0, 2.0, nx + 1) + np.r_[0, np.sin(np.arange(1, nx)) * 0.1, 0]
    edges_z = np.linspace(-2.0, 2.0, nz + 1)
    grid = Grid(edges_x, edges_z, 5.0)
    m = frame_moments(grid, np.array([[cx, 0.0, cz]]), None, np.array([r]), None)
    assert m["volume"].sum() == pytest.approx(BALL * r**3, rel=1e-12)
    assert m["volume"].min() >= 0.0 and m["volume"].max() <= BALL * r**3 * (1 + 1e-12)


def test_sphere_outside_the_grid_adds_nothing_and_bad_rows_are_refused():
    grid = Grid([0.0, 1.0], [0.0, 1.0], 1.0)
    pos = np.array([[3.0, 0.0, 0.5], [1.1, 0.0, 0.5]])
    m = frame_moments(grid, pos, None, np.array([0.2, 0.2]), None)
    # only the second sphere pokes into the bin: a cap of height 0.1
    h = 0.1
    assert m["volume"][0, 0] == pytest.approx(math.pi * h * h * (3 * 0.2 - h) / 3, rel=1e-12)
    assert m["count"].sum() == 0
    # float32 input is binned in float64, identically
    m32 = frame_moments(grid, pos.astype(np.float32), None, np.array([0.2, 0.2], np.float32), None)
    np.testing.assert_allclose(
        m32["volume"],
        frame_moments(
            grid, pos.astype(np.float32).astype(float), None, np.float32(0.2) * np.ones(2), None
        )["volume"],
        rtol=1e-15,
    )
    with pytest.raises(
        ValueError, match=r"position has 1 non-finite row\(s\) \(NaN or inf\), the first at index 1"
    ):
        frame_moments(grid, np.array([[0.5, 0, 0.5], [np.nan, 0, 0.5]]), None, None, None)
    with pytest.raises(ValueError, match=r"radius must be positive; received -0.1 at index 0"):
        frame_moments(grid, pos, None, np.array([-0.1, 0.2]), None)
