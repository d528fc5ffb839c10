"""The fast paths of the fields (issue 13) against plain references.

- ``volume_moments`` (one wedge per corner, only the cutting faces evaluated) equals, bit
  for bit, the bin-by-bin sum of ``sphere_prism_volume`` (itself tested against
  quadrature in test_packing.py), on bins wider and narrower than the beads, with spheres
  on bin edges and sticking out of the grid;
- ``particle_moments`` (one record per bin) equals an independent plain-numpy binning
  (``np.searchsorted`` + ``np.add.at``) to round-off;
- ``derive`` on in-memory moments equals its ``xarray.apply_ufunc`` path (taken for
  dask-backed moments), for every option.
"""

from __future__ import annotations

import numpy as np
import pytest

from granflow.fields import Grid, derive, frame_moments, moments_to_dataset, pool
from granflow.fields import _kernels as K


def _bin_by_bin_volumes(grid, pos, rad):
    """Every sphere into every bin of the grid it may reach, in bead order, by the
    reference closed form (the kernel's previous inner loop)."""
    out = np.zeros(grid.shape)
    xe, ze = grid.x_edges, grid.z_edges
    for (cx, _, cz), r in zip(pos, rad):
        for i in range(grid.nx):
            if xe[i + 1] < cx - r or xe[i] > cx + r:
                continue
            for j in range(grid.nz):
                if ze[j + 1] < cz - r or ze[j] > cz + r:
                    continue
                out[i, j] += K.sphere_prism_volume(r, cx, cz, xe[i], xe[i + 1], ze[j], ze[j + 1])
    return out


@pytest.mark.parametrize("bin_over_d", [2.5, 1.3, 0.7, 0.4])
def test_volume_kernel_is_the_bin_by_bin_closed_form_bit_for_bit(bin_over_d):
    rng = np.random.default_rng(13)
    d = 1.0
    b = bin_over_d * d
    grid = Grid(np.arange(6) * b, np.arange(5) * b, 1.0)
    n = 300
    pos = np.c_[
        rng.uniform(-0.6 * d, 5 * b + 0.6 * d, n),
        rng.uniform(0, 1, n),
        rng.uniform(-0.6 * d, 4 * b + 0.6 * d, n),
    ]
    rad = rng.uniform(0.3, 0.5, n) * d
    # spheres touching a face from inside and from outside, centres on edges and corners
    pos[:8, 0] = grid.x_edges[1] + np.array([0, rad[1], -rad[2], 0, 0.5 * rad[4], 0, 0, 0])
    pos[:8, 2] = grid.z_edges[2] + np.array([0, 0, 0, rad[3], -0.5 * rad[4], 0, 0, 0])
    pos[5, 0], pos[6, 2] = grid.x_edges[0], grid.z_edges[-1]
    vol = np.zeros(grid.shape)
    K.volume_moments(grid.x_edges, grid.z_edges, pos, rad, vol)
    np.testing.assert_array_equal(vol, _bin_by_bin_volumes(grid, pos, rad))


def _numpy_moments(grid, pos, vel, mass, period):
    """frame_moments' particle sums by searchsorted and np.add.at (no numba)."""
    ix = np.searchsorted(grid.x_edges, pos[:, 0], side="right") - 1
    iz = np.searchsorted(grid.z_edges, pos[:, 2], side="right") - 1
    ok = (ix >= 0) & (ix < grid.nx) & (iz >= 0) & (iz < grid.nz)
    ix, iz, p, v, m = ix[ok], iz[ok], pos[ok], vel[ok], mass[ok]
    xh = np.c_[
        p[:, 0] - grid.x[ix],
        (p[:, 1] - grid.y_centre + period / 2) % period - period / 2,
        p[:, 2] - grid.z[iz],
    ]
    per_bead = {
        "count": np.ones(len(p), np.int64),
        "mass": m,
        "position": xh,
        "position_position": xh[:, :, None] * xh[:, None, :],
        "momentum": m[:, None] * v,
        "momentum_flux": m[:, None, None] * v[:, :, None] * v[:, None, :],
        "velocity": v,
        "velocity_position": v[:, :, None] * xh[:, None, :],
        "velocity_velocity": v[:, :, None] * v[:, None, :],
    }
    out = {}
    for name, vals in per_bead.items():
        acc = np.zeros(grid.shape + vals.shape[1:], vals.dtype)
        np.add.at(acc, (ix, iz), vals)
        out[name] = acc
    return out


def test_particle_moments_equal_a_plain_numpy_binning():
    rng = np.random.default_rng(7)
    grid = Grid.for_drum(0.05, 0.01, 0.0075)
    n = 5000
    pos = np.c_[
        rng.uniform(-0.06, 0.06, n), rng.uniform(-0.02, 0.03, n), rng.uniform(-0.06, 0.06, n)
    ]
    vel = rng.normal(size=(n, 3))
    mass = rng.uniform(1e-5, 2e-5, n)
    got = frame_moments(grid, pos, vel, np.full(n, 1e-3), mass, period=0.01)
    want = _numpy_moments(grid, pos, vel, mass, 0.01)
    for name, arr in want.items():
        assert got[name].shape == arr.shape, name
        if arr.dtype.kind == "i":
            np.testing.assert_array_equal(got[name], arr, err_msg=name)
        else:
            scale = np.abs(arr).max()
            np.testing.assert_allclose(got[name], arr, rtol=0, atol=1e-12 * scale, err_msg=name)


def _stack(n_frames=3, n=4000, contacts=True):
    rng = np.random.default_rng(11)
    grid = Grid.for_drum(0.05, 0.01, 0.01)
    moms = []
    for _ in range(n_frames):
        pos = np.c_[
            rng.uniform(-0.05, 0.05, n), rng.uniform(0, 0.01, n), rng.uniform(-0.05, 0.0, n)
        ]
        vel = np.c_[3 * pos[:, 2], np.zeros(n), -3 * pos[:, 0]] + 0.01 * rng.normal(size=(n, 3))
        kw = {}
        if contacts:
            pairs = np.c_[np.arange(n - 1), np.arange(1, n)][::3]
            br = pos[pairs[:, 0]] - pos[pairs[:, 1]]
            kw = dict(pairs=pairs, pair_force=rng.normal(size=(len(pairs), 3)), pair_branch=br)
        moms.append(frame_moments(grid, pos, vel, np.full(n, 1e-3), np.full(n, 1e-5), **kw))
    attrs = {"bead_diameter": 0.002, "particle_density": 2500.0}
    return moments_to_dataset(moms, grid, np.arange(n_frames) * 0.1, np.arange(n_frames), attrs)


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"method": "componentwise", "min_count": 6},
        {"kinetic_stress": "regression", "shear_rate": "full"},
    ],
)
@pytest.mark.parametrize("contacts", [True, False])
def test_derive_in_memory_equals_the_apply_ufunc_path(options, contacts):
    ds = _stack(contacts=contacts)
    fast = derive(ds, **options)
    slow = derive(ds.chunk({"time": 1}), **options).compute()
    assert list(fast.data_vars) == list(slow.data_vars)
    assert fast.attrs == slow.attrs
    for name in fast.data_vars:
        assert fast[name].dims == slow[name].dims, name
        assert fast[name].attrs == slow[name].attrs, name
        np.testing.assert_array_equal(fast[name].values, slow[name].values, err_msg=name)
    for name in slow.coords:
        np.testing.assert_array_equal(fast[name].values, slow[name].values, err_msg=name)


def test_derive_of_pooled_and_transposed_moments():
    ds = _stack(n_frames=4)
    pooled = pool(ds, time=2)
    again = derive(pooled)  # in memory, pooled dims
    slow = derive(pooled.chunk({"time": 1})).compute()
    for name in again.data_vars:
        np.testing.assert_array_equal(again[name].values, slow[name].values, err_msg=name)
    # a layout other than (time, x, z, ...) takes the xarray path and gives the same fields
    flipped = derive(ds.transpose("z", "x", "time", ...))
    plain = derive(ds)
    for name in plain.data_vars:
        np.testing.assert_array_equal(
            flipped[name].transpose(*plain[name].dims).values, plain[name].values, err_msg=name
        )


@pytest.mark.parametrize("options", [{}, {"kinetic_stress": "regression", "shear_rate": "full"}])
def test_derive_arrays_equals_derive(options):
    from granflow.fields import derive_arrays

    ds = _stack()
    moments = {k[len("moment_") :]: ds[k].values for k in ds.data_vars}
    got = derive_arrays(
        moments, ds["bin_volume"].values, bead_diameter=0.002, particle_density=2500.0, **options
    )
    want = derive(ds, **options)
    fields = [v for v in want.data_vars if not v.startswith("moment_")]
    assert list(got) == fields
    for name in fields:
        np.testing.assert_array_equal(got[name], want[name].values, err_msg=name)
    with pytest.raises(ValueError, match="kinetic_stress must be one of"):
        derive_arrays(moments, ds["bin_volume"].values, kinetic_stress="fluctuation")


def _bin(edges, x):
    # the half-open bin of x, -1 below the grid and n above it (the kernels' locate)
    return int(np.searchsorted(edges, x, side="right")) - 1


def _virial_reference(xe, ze, pos, first, force, branch):
    """The virial kernel as it was before its fast paths (every contact located from
    scratch, every candidate bin clipped by clip_fraction), in plain Python."""
    nx, nz = xe.size - 1, ze.size - 1
    out = np.zeros((nx, nz, 3, 3))
    for k, p in enumerate(first):
        px, pz = pos[p, 0], pos[p, 2]
        dx, dz = -branch[k, 0], -branch[k, 2]
        qx, qz = px + dx, pz + dz
        ip, jp = _bin(xe, px), _bin(ze, pz)
        if (
            0 <= ip < nx
            and 0 <= jp < nz
            and xe[ip] <= qx < xe[ip + 1]
            and ze[jp] <= qz < ze[jp + 1]
        ):
            out[ip, jp] += force[k][:, None] * branch[k][None, :]
            continue
        i0, i1 = _bin(xe, min(px, qx)), _bin(xe, max(px, qx))
        j0, j1 = _bin(ze, min(pz, qz)), _bin(ze, max(pz, qz))
        if i1 < 0 or i0 >= nx or j1 < 0 or j0 >= nz:
            continue
        for i in range(max(i0, 0), min(i1, nx - 1) + 1):
            for j in range(max(j0, 0), min(j1, nz - 1) + 1):
                w = K.clip_fraction(px, pz, dx, dz, xe[i], xe[i + 1], ze[j], ze[j + 1])
                if w > 0.0:
                    out[i, j] += (w * force[k])[:, None] * branch[k][None, :]
    return out


@pytest.mark.parametrize("bin_over_reach", [3.0, 1.0, 0.3])
def test_virial_kernel_is_the_clipped_sum_bit_for_bit(bin_over_reach):
    """Grouped first beads (one locate per bead), segments along edges and axes, crossing
    several bins and leaving the grid: the kernel's sums equal the clip-every-bin loop."""
    rng = np.random.default_rng(5)
    b = 1.0
    xe, ze = np.arange(7) * b, np.arange(5) * b + 0.25
    n, m = 120, 700
    pos = np.c_[rng.uniform(-0.5, 6.5, n), rng.uniform(0, 1, n), rng.uniform(-0.3, 4.8, n)]
    pos[:6, 0] = xe[2]  # centres on edges and corners
    pos[3:9, 2] = ze[1]
    first = np.sort(rng.integers(0, n, m))  # grouped by first bead, as in H5MD files
    branch = rng.normal(size=(m, 3)) * (b / bin_over_reach)
    branch[:40, 0] = 0.0  # parallel to a slab
    branch[40:80, 2] = 0.0
    branch[80:90, [0, 2]] = 0.0  # a point
    branch[90:100, 0] = pos[first[90:100], 0] - xe[3]  # ends on an edge
    force = rng.normal(size=(m, 3))
    got = np.zeros((xe.size - 1, ze.size - 1, 3, 3))
    K.virial_moments(xe, ze, pos, first, force, branch, got)
    want = _virial_reference(xe, ze, pos, first, force, branch)
    np.testing.assert_array_equal(got, want)


def _particle_reference(xe, ze, y_centre, period, pos, vel, mass):
    """The particle kernel as it was before the symmetric sums: every product of all
    nine components of each tensor added per bead, in bead order, in plain Python."""
    nx, nz = xe.size - 1, ze.size - 1
    acc = np.zeros((nx * nz, K.P_COLUMNS))
    count = np.zeros((nx, nz), np.int64)
    for k in range(len(pos)):
        ix, iz = _bin(xe, pos[k, 0]), _bin(ze, pos[k, 2])
        if not (0 <= ix < nx and 0 <= iz < nz):
            continue
        y = pos[k, 1] - y_centre
        y -= period * np.floor(y / period + 0.5)
        xh = [pos[k, 0] - 0.5 * (xe[ix] + xe[ix + 1]), y, pos[k, 2] - 0.5 * (ze[iz] + ze[iz + 1])]
        count[ix, iz] += 1
        o = acc[ix * nz + iz]
        o[K.P_MASS] += mass[k]
        for a in range(3):
            va, mva = vel[k, a], mass[k] * vel[k, a]
            o[K.P_POSITION + a] += xh[a]
            o[K.P_VELOCITY + a] += va
            o[K.P_MOMENTUM + a] += mva
            for b in range(3):
                o[K.P_POSITION_POSITION + 3 * a + b] += xh[a] * xh[b]
                o[K.P_VELOCITY_POSITION + 3 * a + b] += va * xh[b]
                o[K.P_VELOCITY_VELOCITY + 3 * a + b] += va * vel[k, b]
                o[K.P_MOMENTUM_FLUX + 3 * a + b] += mva * vel[k, b]
    return acc, count


def test_particle_kernel_is_the_full_tensor_sum_bit_for_bit():
    """Upper triangles mirrored after the loop give the nine-component sums bit for bit,
    also when the kernel adds a second frame into the same record."""
    rng = np.random.default_rng(3)
    xe, ze = np.linspace(-1.0, 1.0, 6), np.linspace(-0.8, 1.2, 5)
    n = 3000
    pos = np.c_[rng.uniform(-1.2, 1.2, n), rng.uniform(-0.5, 1.5, n), rng.uniform(-1, 1.4, n)]
    pos[:5, 0] = xe[2]  # on edges
    vel = rng.normal(size=(n, 3)) * [1.0, 1e-3, 30.0]
    mass = rng.uniform(0.5, 2.0, n)
    acc = np.zeros((xe.size - 1) * (ze.size - 1) * K.P_COLUMNS).reshape(-1, K.P_COLUMNS)
    count = np.zeros((xe.size - 1, ze.size - 1), np.int64)
    h = n // 2
    for sl in (slice(0, h), slice(h, n)):  # two frames into one record
        K.particle_moments(xe, ze, 0.3, 1.0, pos[sl], vel[sl], mass[sl], True, True, count, acc)
    want, want_count = _particle_reference(xe, ze, 0.3, 1.0, pos, vel, mass)
    np.testing.assert_array_equal(count, want_count)
    np.testing.assert_array_equal(acc, want)


def _particle_case(case):
    """Edges and beads of one corner case of the particle kernel (seeded)."""
    rng = np.random.default_rng(17)
    xe, ze = np.linspace(-1.0, 1.0, 6), np.linspace(-0.8, 1.2, 5)
    n = 400
    pos = np.c_[rng.uniform(-1, 1, n), rng.uniform(-0.5, 1.5, n), rng.uniform(-0.8, 1.2, n)]
    if case == "one bead":
        pos = pos[:1]
    elif case == "no beads":
        pos = pos[:0]
    elif case == "outside the grid":
        pos[::3, 0] += 5.0  # beyond the last x edge
        pos[1::3, 2] -= 5.0  # below the first z edge
        pos[:4, 0] = xe[-1]  # on the upper edge: outside (half-open bins)
    elif case == "NaN positions":
        pos[::7, 0] = np.nan  # not binned
        pos[3::7, 2] = np.nan
        pos[5::7, 1] = np.nan  # binned, its sums NaN
    elif case == "empty bins":
        pos[:, 0] = rng.uniform(-1.0, -0.6, n)  # only the first column of bins
    elif case == "non-uniform edges":
        xe = np.array([-1.0, -0.9, -0.2, 0.0, 0.35, 1.0])
        pos[:10, 0] = xe[1:-1].repeat(3)[:10]  # on inner edges
    vel = rng.normal(size=(len(pos), 3))
    mass = rng.uniform(0.5, 2.0, len(pos))
    return xe, ze, pos, vel, mass


#: record columns the particle kernel leaves untouched without velocities / masses
_VELOCITY_COLUMNS = np.r_[K.P_VELOCITY : K.P_VELOCITY + 3, K.P_MOMENTUM : K.P_COLUMNS]
_MASS_COLUMNS = np.r_[K.P_MASS, K.P_MOMENTUM : K.P_MOMENTUM + 3, K.P_MOMENTUM_FLUX : K.P_COLUMNS]


@pytest.mark.parametrize(
    "case",
    [
        "one bead",
        "no beads",
        "outside the grid",
        "NaN positions",
        "empty bins",
        "non-uniform edges",
    ],
)
@pytest.mark.parametrize("has_vel, has_mass", [(True, True), (True, False), (False, True)])
def test_particle_kernel_corner_cases_bit_for_bit(case, has_vel, has_mass):
    """The in-place record updates on every path (beads dropped outside the grid or for a
    NaN coordinate, empty bins, binary-search edges, one bead, none) equal the plain loop,
    added into a record that already holds an earlier frame's sums."""
    xe, ze, pos, vel, mass = _particle_case(case)
    nx, nz = xe.size - 1, ze.size - 1
    _, _, pos0, vel0, mass0 = _particle_case("one bead")  # the earlier frame
    acc = np.zeros((nx * nz, K.P_COLUMNS))
    count = np.zeros((nx, nz), np.int64)
    for p, v, m in ((pos0, vel0, mass0), (pos, vel, mass)):
        K.particle_moments(
            xe,
            ze,
            0.3,
            1.0,
            p,
            v if has_vel else np.zeros((0, 3)),
            m if has_mass else np.zeros(0),
            has_vel,
            has_mass,
            count,
            acc,
        )
    # the reference loop over both frames' beads in order: the kernel's additions
    want, want_count = _particle_reference(
        xe, ze, 0.3, 1.0, np.r_[pos0, pos], np.r_[vel0, vel], np.r_[mass0, mass]
    )
    if not has_vel:
        want[:, _VELOCITY_COLUMNS] = 0.0
    if not has_mass:
        want[:, _MASS_COLUMNS] = 0.0
    np.testing.assert_array_equal(count, want_count)
    np.testing.assert_array_equal(acc, want)
    if case == "empty bins":
        empty = (count == 0).ravel()
        assert empty.sum() >= nx * nz - nz - 1 and (acc[empty] == 0.0).all()
