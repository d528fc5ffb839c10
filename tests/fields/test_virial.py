"""Contact virial with exact segment weights (issue 3, test 3).

Over a partition covering every branch segment, Σ σc V_bin = -Σ f ⊗ x_αβ. The weights of
one segment telescope (see granflow.fields._kernels), so the partition sums agree to
round-off: compared at 1e-12 relative to the largest component of the total virial.
Per-bin values are checked against naive.virial, which sorts edge crossings instead of
clipping (an independent route), at the same tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest
from granflow_fields_naive import segment_weights
from granflow_fields_naive import virial as naive_virial
from hypothesis import given, settings
from hypothesis import strategies as st

from granflow.fields import Grid, derive, frame_moments, moments_to_dataset
from granflow.fields._kernels import clip_fraction


def _random_contacts(rng, n, m, lo, hi, period, reach):
    pos = np.c_[rng.uniform(lo, hi, n), rng.uniform(0, period, n), rng.uniform(lo, hi, n)]
    a = rng.integers(0, n, m)
    b = rng.integers(0, n, m)
    keep = a != b
    pairs = np.c_[a[keep], b[keep]]
    force = rng.normal(size=(len(pairs), 3))
    branch = pos[pairs[:, 0]] - pos[pairs[:, 1]]
    branch[:, 1] -= period * np.round(branch[:, 1] / period)  # minimum image along y
    # shorten the segments to the chosen reach (long ones cross many bins)
    scale = np.minimum(1.0, reach / np.linalg.norm(branch[:, [0, 2]], axis=1))
    branch *= scale[:, None]
    return pos, pairs, force, branch


def test_partition_invariant_with_segments_crossing_many_bins_and_the_seam():
    rng = np.random.default_rng(11)
    period = 0.02
    grid = Grid(np.linspace(-0.1, 0.1, 21), np.linspace(-0.1, 0.1, 17), period)
    pos, pairs, force, branch = _random_contacts(rng, 300, 2000, -0.05, 0.05, period, reach=0.05)
    seam = np.abs(pos[pairs[:, 0], 1] - pos[pairs[:, 1], 1]) > period / 2
    assert seam.sum() > 100  # many contacts wrap across the periodic seam
    crossing = [
        len(segment_weights(grid, pos[a], pos[a] - br)) for (a, _), br in zip(pairs, branch)
    ]
    assert max(crossing) >= 6  # some segments cross many bins
    m = frame_moments(grid, pos, None, None, None, pairs, force, branch, period=period)
    total = -np.einsum("ka,kb->ab", force, branch)
    ds = derive(moments_to_dataset([m], grid, [0.0], [0]))
    assert "stress_contact" in ds
    sv = (ds.stress_contact * ds.bin_volume).sum(["x", "z"]).isel(time=0).values
    np.testing.assert_allclose(sv, total, rtol=0, atol=1e-12 * np.abs(total).max())


def test_per_bin_virial_matches_the_naive_crossing_sort():
    rng = np.random.default_rng(5)
    grid = Grid(np.r_[-0.1, -0.03, 0.0, 0.011, 0.05, 0.1], np.linspace(-0.1, 0.1, 7), 0.02)
    pos, pairs, force, branch = _random_contacts(rng, 100, 300, -0.09, 0.09, 0.02, reach=0.08)
    m = frame_moments(grid, pos, None, None, None, pairs, force, branch)
    ref = naive_virial(grid, pos, pairs, force, branch)
    np.testing.assert_allclose(m["virial"], ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_branch_computed_by_minimum_image_equals_the_given_one():
    rng = np.random.default_rng(2)
    period = 0.01
    grid = Grid(np.linspace(0, 1, 5), np.linspace(0, 1, 5), period)
    pos = np.c_[rng.uniform(0.1, 0.9, 50), rng.uniform(0, period, 50), rng.uniform(0.1, 0.9, 50)]
    pairs = np.c_[np.arange(49), np.arange(1, 50)]
    force = rng.normal(size=(49, 3))
    br = pos[pairs[:, 0]] - pos[pairs[:, 1]]
    br[:, 1] -= period * np.round(br[:, 1] / period)
    m1 = frame_moments(grid, pos, None, None, None, pairs, force, br)
    m2 = frame_moments(grid, pos, None, None, None, pairs, force, None, period=period)
    np.testing.assert_allclose(m1["virial"], m2["virial"], rtol=1e-14, atol=0)


def test_degenerate_segments_count_once():
    """A branch along y only is a point in (x, z); one lying on a bin edge, or running
    along an edge, is assigned to exactly one bin (half-open slabs)."""
    grid = Grid([0.0, 1.0, 2.0], [0.0, 1.0, 2.0], 1.0)
    assert clip_fraction(1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0) == 0.0
    assert clip_fraction(1.0, 1.0, 0.0, 0.0, 1.0, 2.0, 1.0, 2.0) == 1.0
    pos = np.array([[1.0, 0.1, 1.0], [1.0, 0.9, 1.0], [1.0, 0.5, 0.2], [1.0, 0.5, 1.7]])
    pairs = np.array([[0, 1], [2, 3]])
    force = np.array([[0.0, 3.0, 0.0], [0.0, 0.0, 2.0]])
    branch = pos[pairs[:, 0]] - pos[pairs[:, 1]]
    m = frame_moments(grid, pos, None, None, None, pairs, force, branch)
    total = np.einsum("ka,kb->ab", force, branch)
    np.testing.assert_allclose(m["virial"].sum((0, 1)), total, rtol=1e-15)
    # the y-only contact sits on the corner point (1, 1): it belongs to bin (1, 1) alone
    assert m["virial"][1, 1, 1, 1] == pytest.approx(3.0 * -0.8)
    # the vertical segment on the edge x = 1 belongs to the column ix = 1 only
    assert np.all(m["virial"][0, :, 2, 2] == 0.0)
    assert m["virial"][1, :, 2, 2].sum() == pytest.approx(2.0 * -1.5)


@settings(max_examples=80, deadline=None)
@given(
    p=st.tuples(st.floats(-0.9, 0.9), st.floats(-0.9, 0.9)),
    q=st.tuples(st.floats(-0.9, 0.9), st.floats(-0.9, 0.9)),
    nx=st.integers(1, 9),
    nz=st.integers(1, 9),
)
def test_hypothesis_segment_weights_sum_to_one(p, q, nx, nz):
    grid = Grid(np.linspace(-1, 1, nx + 1), np.linspace(-1, 1, nz + 1), 1.0)
    pos = np.array([[p[0], 0.0, p[1]], [q[0], 0.0, q[1]]])
    force = np.array([[1.0, 0.0, 0.0]])
    branch = (pos[0] - pos[1])[None] + np.array([[0.0, 0.5, 0.0]])  # y part: any

    m = frame_moments(grid, pos, None, None, None, np.array([[0, 1]]), force, branch)
    w = m["virial"][..., 0, :] @ branch[0] / (branch[0] @ branch[0])  # force = e_x
    assert w.sum() == pytest.approx(1.0, rel=1e-13)
    assert w.min() >= -1e-15


def test_wall_contacts_add_to_the_virial():
    grid = Grid([0.0, 1.0, 2.0], [0.0, 1.0], 1.0)
    pos = np.array([[0.5, 0.5, 0.5]])
    # wall at x = 1.5 pushing the bead towards -x; branch = bead - contact point
    m = frame_moments(
        grid,
        pos,
        None,
        None,
        None,
        wall_bead=np.array([0]),
        wall_force=np.array([[-2.0, 0.0, 0.0]]),
        wall_branch=np.array([[-1.0, 0.0, 0.0]]),
    )
    # segment from x = 0.5 to 1.5: half in each bin
    assert m["virial"][0, 0, 0, 0] == pytest.approx(1.0)
    assert m["virial"][1, 0, 0, 0] == pytest.approx(1.0)


def test_bad_contact_input_messages():
    grid = Grid([0.0, 1.0], [0.0, 1.0], 1.0)
    pos = np.zeros((3, 3)) + 0.5
    with pytest.raises(ValueError, match=r"pairs index particles 0..5 but there are 3 particles"):
        frame_moments(grid, pos, None, None, None, np.array([[0, 5]]), np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"pairs were given without pair_force"):
        frame_moments(grid, pos, None, None, None, np.array([[0, 1]]))
    with pytest.raises(
        ValueError, match=r"pair_force must have shape \(1, 3\); received shape \(2, 3\)"
    ):
        frame_moments(grid, pos, None, None, None, np.array([[0, 1]]), np.zeros((2, 3)))
    with pytest.raises(
        TypeError, match=r"pairs must be integer particle indices; received dtype float64"
    ):
        frame_moments(grid, pos, None, None, None, np.array([[0.0, 1.0]]), np.zeros((1, 3)))
