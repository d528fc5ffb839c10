"""The bin grid: drum coverage, the inside mask, round trips and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from granflow_fields_naive import members

from granflow.fields import Grid, frame_moments, moments_to_dataset


def test_for_drum_covers_the_drum_symmetrically_with_square_bins():
    g = Grid.for_drum(0.225, 0.024, 0.0075, centre=(0.01, -0.02))
    assert g.shape == (60, 60)
    np.testing.assert_allclose(g.dx, 0.0075, rtol=1e-12)
    np.testing.assert_allclose(g.x_edges[[0, -1]], [0.01 - 0.225, 0.01 + 0.225], rtol=1e-12)
    np.testing.assert_allclose(g.z.mean(), -0.02, atol=1e-15)
    np.testing.assert_allclose(g.bin_volume, 0.0075**2 * 0.024, rtol=1e-12)
    # a bin size that does not divide the diameter: one more bin, still centred
    g2 = Grid.for_drum(0.1, 0.01, 0.03)
    assert g2.nx == 7 and g2.x_edges[0] < -0.1 and g2.x_edges[-1] > 0.1


def test_inside_mask_matches_dense_sampling_of_each_bin():
    """A bin is inside iff every point of it lies in the disc: check by sampling a
    21 x 21 lattice of points in each bin (corners included)."""
    g = Grid.for_drum(0.1, 0.01, 0.0175, centre=(0.003, 0.002))
    s = np.linspace(0, 1, 21)
    want = np.zeros(g.shape, bool)
    for i in range(g.nx):
        for j in range(g.nz):
            X = g.x_edges[i] + s[:, None] * g.dx[i] - g.centre[0]
            Z = g.z_edges[j] + s[None, :] * g.dz[j] - g.centre[1]
            want[i, j] = np.all(X**2 + Z**2 <= 0.1**2)
    np.testing.assert_array_equal(g.inside, want)
    assert 0 < g.inside.sum() < g.inside.size
    assert Grid([0.0, 1.0], [0.0, 1.0], 1.0).inside.all()  # no drum: all inside


def test_particle_assignment_is_half_open_and_matches_naive():
    rng = np.random.default_rng(0)
    g = Grid(np.array([0.0, 0.3, 0.5, 1.0]), np.array([0.0, 0.5, 1.0]), 1.0)
    pos = np.r_[
        rng.uniform(-0.1, 1.1, (500, 3)), [[0.3, 0.5, 0.5], [1.0, 0.5, 0.2], [0.0, 0.0, 0.0]]
    ]
    m = frame_moments(g, pos, None, None, None)
    want = np.zeros(g.shape, int)
    for (i, j), idx in members(g, pos).items():
        want[i, j] = len(idx)
    np.testing.assert_array_equal(m["count"], want)
    assert m["snapshots"].tolist() == [[1, 1]] * 3


def test_for_extent_and_dataset_round_trip():
    g = Grid.for_extent((0.0, 0.1), (-0.05, 0.02), 0.03, 0.01)
    assert g.x_edges[0] == 0.0 and g.x_edges[-1] > 0.1 and g.z_edges[-1] > 0.02
    ds = moments_to_dataset([frame_moments(g, np.zeros((1, 3)), None, None, None)], g, [0.0], [5])
    assert Grid.from_dataset(ds) == g
    gd = Grid.for_drum(0.05, 0.01, 0.01)
    ds2 = moments_to_dataset(
        [frame_moments(gd, np.zeros((1, 3)), None, None, None)], gd, [0.0], [5]
    )
    assert Grid.from_dataset(ds2) == gd
    np.testing.assert_array_equal(ds2.inside.values, gd.inside)
    assert ds2.x.attrs["units"] == "m" and ds2.bin_volume.attrs["units"] == "m3"


def test_bad_grid_messages():
    with pytest.raises(ValueError, match=r"x_edges must be strictly increasing"):
        Grid([0.0, 0.0, 1.0], [0.0, 1.0], 1.0)
    with pytest.raises(
        ValueError,
        match=r"z_edges must be a 1-D array of at least 2 bin edges \(m\); received shape \(1,\)",
    ):
        Grid([0.0, 1.0], [0.0], 1.0)
    with pytest.raises(ValueError, match=r"length_y must be a positive finite length"):
        Grid([0.0, 1.0], [0.0, 1.0], 0.0)
    with pytest.raises(
        ValueError, match=r"period must be the positive periodic length of the drum"
    ):
        Grid.for_drum(0.1, None, 0.01)
    with pytest.raises(ValueError, match=r"bin_size must be a positive length \(m\); received -1"):
        Grid.for_drum(0.1, 0.01, -1)
    with pytest.raises(ValueError, match=r"lacks the attribute 'grid_x_edges'"):
        import xarray as xr

        Grid.from_dataset(xr.Dataset())


def test_period_must_match_the_grid():
    g = Grid.for_drum(0.05, 0.01, 0.01)
    with pytest.raises(
        ValueError, match=r"period 0.02 m differs from the length the grid's bins span"
    ):
        frame_moments(g, np.zeros((1, 3)), None, None, None, period=0.02)


def test_huge_finite_values_are_not_mistaken_for_nan():
    """The fast finite check sums the array; an overflowing sum falls back to the exact
    check, so finite values far from the grid are simply outside it."""
    g = Grid([0.0, 1.0], [0.0, 1.0], 1.0)
    pos = np.array([[1e308, 0.0, 1e308], [1e308, 0.0, 1e308], [0.5, 0.5, 0.5]])
    m = frame_moments(g, pos, None, None, None)
    assert m["count"].tolist() == [[1]]
