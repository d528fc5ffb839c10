"""Issue 2, test 4: a contact across the periodic seam equals the same contact in the middle."""

import numpy as np

import granflow as gf

R = 0.0015
L = 0.012
GLASS = gf.Material(
    density=2500,
    friction=0.5,
    restitution_normal=0.56,
    restitution_tangential=0.46,
    contact_duration=1e-4,
)


def _pair(y0, overlap=2e-5):
    """Two beads touching along a slanted line, the first at y = y0 (mod L)."""
    n = np.array([0.3, 0.9, 0.2])
    n /= np.linalg.norm(n)
    x0 = np.array([0.001, y0, -0.002])
    x1 = x0 + (2 * R - overlap) * n
    v = [[0.02, -0.05, 0.01], [-0.03, 0.04, 0.0]]
    w = [[10.0, -3.0, 5.0], [-2.0, 7.0, 1.0]]
    return gf.Scene([x0, x1], R, v, w, material=GLASS, gravity=(0, 0, 0), period=L)


def test_seam_contact_equals_middle_contact():
    seam = gf.dem.Engine(_pair(L - 0.0005))  # the second bead wraps to y ~ 0.002
    middle = gf.dem.Engine(_pair(0.004))
    assert seam.x[1, 1] < seam.x[0, 1]  # really across the seam
    for e in (seam, middle):
        assert e.touch.sum() == 1
        e.step(20)
    np.testing.assert_allclose(seam.f, middle.f, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(seam.tq, middle.tq, rtol=1e-9, atol=1e-17)
    np.testing.assert_allclose(seam.v, middle.v, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(seam.w, middle.w, rtol=1e-10, atol=1e-12)
    assert np.abs(seam.f).max() > 1e-3  # a real contact force
    # the branch vector of the stored contact is the minimum image
    pairs, force, branch = seam.contacts()
    assert np.linalg.norm(branch[0]) < 2 * R
    np.testing.assert_allclose(force[0], seam.f[0], rtol=1e-12)


def test_newton_third_law_and_torque_ratio():
    """Force on j is minus the force on i; torques scale with each bead's radius."""
    e = gf.dem.Engine(_pair(0.004))
    e.step(5)
    np.testing.assert_allclose(e.f[0], -e.f[1], rtol=1e-12)
    np.testing.assert_allclose(e.tq[0], e.tq[1], rtol=1e-12)  # equal radii: equal torques
    # the stored contact force is the force on the first bead
    pairs, force, branch = e.contacts()
    assert pairs.tolist() == [[0, 1]]
    np.testing.assert_allclose(force[0], e.f[0], rtol=1e-12)
    # repulsive: the force on bead 0 points along the branch x_0 - x_1
    assert force[0] @ branch[0] > 0
