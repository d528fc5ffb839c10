"""granflow.open / the xarray backend: laziness, analytic fields, contract, dask, foreign files."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import xarray as xr

import granflow
import granflow.readers as gr
from granflow.readers import MissingParameterError

from .synthetic import (
    DENSITY,
    DIAMETER,
    DRUM_RADIUS,
    PERIOD,
    drum_parameters,
    linear_flow_trajectory,
    random_beads,
    write_trajectory,
)

CONTRACT = {
    "bead_count": (("time", "x", "z"), "1"),
    "density": (("time", "x", "z"), "kg m-3"),
    "packing_fraction": (("time", "x", "z"), "1"),
    "velocity": (("time", "x", "z", "i"), "m s-1"),
    "stress_kinetic": (("time", "x", "z", "i", "j"), "Pa"),
    "stress_contact": (("time", "x", "z", "i", "j"), "Pa"),
    "stress": (("time", "x", "z", "i", "j"), "Pa"),
    "pressure": (("time", "x", "z"), "Pa"),
    "shear_stress": (("time", "x", "z", "i", "j"), "Pa"),
    "velocity_gradient": (("time", "x", "z", "i", "j"), "s-1"),
    "velocity_gradient_stderr": (("time", "x", "z", "i", "j"), "s-1"),
    "strain_rate": (("time", "x", "z", "i", "j"), "s-1"),
    "divergence": (("time", "x", "z"), "s-1"),
    "shear_rate": (("time", "x", "z"), "s-1"),
    "inertial_number": (("time", "x", "z"), "1"),
    "friction": (("time", "x", "z"), "1"),
    "coaxiality": (("time", "x", "z"), "degree"),
}


def check_contract(ds, expect_absent=()):
    """The Dataset contract of docs/dataset.rst."""
    for name, (dims, units) in CONTRACT.items():
        if name in expect_absent:
            assert name not in ds.data_vars, name
            continue
        assert name in ds.data_vars, f"{name} missing; notes: {ds.attrs.get('notes')}"
        assert ds[name].dims == dims, (name, ds[name].dims)
        assert ds[name].attrs["units"] == units, name
        assert ds[name].attrs["long_name"], name
    for name, var in ds.variables.items():
        if name not in ("i", "j"):
            assert "units" in var.attrs and "long_name" in var.attrs, name
    assert list(ds.i.values) == ["x", "y", "z"] and list(ds.j.values) == ["x", "y", "z"]
    assert ds.inside.dims == ("x", "z") and ds.inside.dtype == bool
    assert ds.step.dims == ("time",)
    assert ds.x.attrs["units"] == "m" and ds.z.attrs["units"] == "m"


def _bin_of(ds, pos):
    """Naive bin indices of positions from the grid edges in the attrs (-1: outside)."""
    xe, ze = ds.attrs["grid_x_edges"], ds.attrs["grid_z_edges"]
    ix = np.searchsorted(xe, pos[:, 0], side="right") - 1
    iz = np.searchsorted(ze, pos[:, 2], side="right") - 1
    ok = (ix >= 0) & (ix < len(xe) - 1) & (iz >= 0) & (iz < len(ze) - 1)
    return np.where(ok, ix, -1), np.where(ok, iz, -1)


def _contact_trajectory(path, n_frames=400, n=12, seed=0):
    """Many frames, few beads, contacts whose segments stay inside a bin or cross several."""
    rng = np.random.default_rng(seed)
    pos = np.empty((n_frames, n, 3))
    contacts = []
    for t in range(n_frames):
        pos[t], radius, mass = random_beads(rng, n)
        pairs = np.array([[0, 1], [2, 3], [4, 9]])
        branch = pos[t, pairs[:, 0]] - pos[t, pairs[:, 1]]
        branch[:, 1] -= PERIOD * np.round(branch[:, 1] / PERIOD)
        force = 0.3 * branch + rng.normal(scale=1e-3, size=(3, 3))
        contacts.append((pairs, force, branch))
    vel = rng.normal(scale=0.1, size=pos.shape)
    write_trajectory(
        path,
        pos,
        vel,
        radius,
        mass,
        contacts=contacts,
        parameters=drum_parameters(),
        box_edges=(2 * DRUM_RADIUS, PERIOD, 2 * DRUM_RADIUS),
    )
    return pos, vel, radius, mass, contacts


def _fs(ds):
    arr = ds["density"].variable._data
    while not hasattr(arr, "fs"):
        arr = arr.array
    return arr.fs


def test_open_is_lazy_and_reads_only_selected_frames(tmp_path):
    path = tmp_path / "long.h5"
    _contact_trajectory(path)
    ds = granflow.open(path)
    fs = _fs(ds)
    assert ds.sizes["time"] == 400
    assert fs.source.n_frame_reads == 0 and fs.n_binned == 0  # open read no frame
    pick = [3, 50, 51, 120, 200, 201, 202, 300, 350, 399]
    sub = ds.isel(time=pick)
    assert fs.source.n_frame_reads == 0
    _ = sub["density"].values  # reads the selected frames only
    assert fs.source.n_frame_reads == 10 and fs.n_binned == 10
    sub.load()  # every variable of those frames: still one binning per frame
    assert fs.source.n_frame_reads == 10 and fs.n_binned == 10
    np.testing.assert_array_equal(sub.frame.values, pick)
    # integer and outer indexing of non-time axes agree with the full arrays
    full = sub["stress_contact"].values
    np.testing.assert_array_equal(
        ds["stress_contact"].isel(time=50, x=3, j=[0, 2]).values, full[1, 3][:, :, [0, 2]]
    )


SHEAR = np.array([[0.0, 0.0, 3.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # v_x = 3 z: 3 s-1
ROTATION = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 0.0], [-2.0, 0.0, 0.0]])  # rigid, 2 rad s-1


@pytest.mark.parametrize(
    "G, shear_rate", [(SHEAR, 3.0), (ROTATION, 0.0)], ids=["shear", "rotation"]
)
def test_analytic_linear_flow(tmp_path, G, shear_rate):
    """v = drift + G x: L = G exactly, velocity, density and kinetic stress as binned naively.

    Simple shear has shear rate sqrt(2)|D| = 3 s-1; a rigid rotation has D = 0 and an
    antisymmetric L.
    """
    drift = np.array([0.2, 0.0, -0.1])
    path = linear_flow_trajectory(tmp_path / "shear.h5", n_frames=2, n=500, gradient=G, drift=drift)
    ds = granflow.open(path)
    check_contract(
        ds,
        expect_absent=(
            "stress_contact",
            "stress",
            "pressure",
            "shear_stress",
            "inertial_number",
            "friction",
            "coaxiality",
        ),
    )
    assert "no contacts were stored" in ds.attrs["notes"]
    with h5py.File(path) as f:
        pos = f["particles/beads/position/value"][1]
        vel = f["particles/beads/velocity/value"][1]
        m = f["particles/beads/mass"][()]
    f1 = ds.isel(time=1).load()
    ix, iz = _bin_of(f1, pos)
    vbin = f1.bin_volume.values
    nbins = 0
    for a in np.unique(ix[ix >= 0]):
        for b in np.unique(iz[(ix == a)]):
            sel = (ix == a) & (iz == b)
            k = sel.sum()
            assert f1["bead_count"].values[a, b] == k
            np.testing.assert_allclose(
                f1.density.values[a, b], m[sel].sum() / vbin[a, b], rtol=1e-12
            )
            vbar = (m[sel, None] * vel[sel]).sum(0) / m[sel].sum()
            np.testing.assert_allclose(f1.velocity.values[a, b], vbar, rtol=1e-12, atol=1e-15)
            dv = vel[sel] - vbar
            sk = -(m[sel, None, None] * dv[:, :, None] * dv[:, None, :]).sum(0) / vbin[a, b]
            # from raw moments (sum m v v - M vbar vbar): cancellation is bounded by round-off
            # of the raw second moment, so the tolerance scales with it
            raw = np.abs(
                (m[sel, None, None] * vel[sel][:, :, None] * vel[sel][:, None, :]).sum(0)
            ).max()
            np.testing.assert_allclose(
                f1.stress_kinetic.values[a, b], sk, rtol=1e-9, atol=1e-12 * raw / vbin[a, b]
            )
            if k >= 5:  # full least squares recovers G to round-off
                np.testing.assert_allclose(f1.velocity_gradient.values[a, b], G, atol=1e-9)
                np.testing.assert_allclose(
                    f1.shear_rate.values[a, b], shear_rate, rtol=1e-9, atol=1e-9
                )
                np.testing.assert_allclose(f1.strain_rate.values[a, b], (G + G.T) / 2, atol=1e-9)
                np.testing.assert_allclose(f1.divergence.values[a, b], 0.0, atol=1e-9)
                nbins += 1
    assert nbins > 20
    # mass and sphere volume over the partition (all beads inside the grid)
    assert ix.min() >= 0
    np.testing.assert_allclose((f1.density * f1.bin_volume).sum().item(), m.sum(), rtol=1e-12)
    vol = (np.pi / 6 * DIAMETER**3) * len(pos)
    np.testing.assert_allclose((f1.packing_fraction * f1.bin_volume).sum().item(), vol, rtol=1e-10)


def test_regression_kinetic_stress_of_an_exactly_linear_flow_is_zero(tmp_path):
    """granflow.open(kinetic_stress="regression"): v = drift + G x has no fluctuation about
    the regression, while the mean-velocity kinetic stress holds the shear across the bin."""
    path = linear_flow_trajectory(tmp_path / "shear.h5", n_frames=2, n=500, gradient=SHEAR)
    reg = granflow.open(path, kinetic_stress="regression", shear_rate="full")
    assert reg.attrs["fields_kinetic_stress"] == "regression"
    assert reg.attrs["fields_shear_rate"] == "full"
    reg, mean = reg.isel(time=1).load(), granflow.open(path).isel(time=1).load()
    fitted = np.isfinite(reg.velocity_gradient.values).all(axis=(-1, -2))
    assert fitted.sum() > 20
    scale = np.abs(mean.stress_kinetic.values[fitted]).max()
    assert scale > 0
    np.testing.assert_allclose(reg.stress_kinetic.values[fitted], 0.0, atol=1e-9 * scale)
    # no y velocity and no noise: the full and in-plane shear rates agree
    np.testing.assert_allclose(reg.shear_rate.values, mean.shear_rate.values, rtol=1e-9)


def test_analytic_contact_stress(tmp_path):
    """One contact inside a bin: sigma_c = -f b^T / V; over the partition the total virial."""
    n = 6
    pos = np.zeros((1, n, 3))
    b = 2.5 * DIAMETER
    # pair (0, 1) inside the bin with centre near (0.5 b, 0.5 b); pair (2, 3) crosses 3 bins in x
    pos[0, 0] = [0.40 * b, 0.001, 0.30 * b]
    pos[0, 1] = [0.60 * b, 0.002, 0.70 * b]
    pos[0, 2] = [-1.2 * b, 0.004, -0.5 * b]
    pos[0, 3] = [1.3 * b, 0.004, -0.4 * b]
    pos[0, 4] = [0.0, 0.011, 5 * b]
    pos[0, 5] = [0.0, 0.001, 5 * b]  # pair (4, 5) across the periodic seam
    pairs = np.array([[0, 1], [2, 3], [4, 5]])
    branch = pos[0, pairs[:, 0]] - pos[0, pairs[:, 1]]
    branch[:, 1] -= PERIOD * np.round(branch[:, 1] / PERIOD)
    force = np.array([[1.0, 0.0, -2.0], [0.5, 0.1, 0.0], [0.0, 3.0, 0.0]])
    m = np.full(n, DENSITY * np.pi / 6 * DIAMETER**3)
    path = write_trajectory(
        tmp_path / "c.h5",
        pos,
        np.zeros_like(pos),
        np.full(n, DIAMETER / 2),
        m,
        contacts=[(pairs, force, branch)],
        parameters=drum_parameters(),
    )
    full = granflow.open(path)
    check_contract(full)
    ds = full.isel(time=0).load()
    V = ds.bin_volume.values
    xe, ze = ds.attrs["grid_x_edges"], ds.attrs["grid_z_edges"]
    a = np.searchsorted(xe, 0.5 * b) - 1
    c = np.searchsorted(ze, 0.5 * b) - 1
    assert xe[a] <= pos[0, 0, 0] < xe[a + 1] and xe[a] <= pos[0, 1, 0] < xe[a + 1]
    assert ze[c] <= pos[0, 0, 2] < ze[c + 1] and ze[c] <= pos[0, 1, 2] < ze[c + 1]
    np.testing.assert_allclose(
        ds.stress_contact.values[a, c], -np.outer(force[0], branch[0]) / V[a, c], rtol=1e-12
    )
    total = (ds.stress_contact * ds.bin_volume).sum(["x", "z"]).values
    np.testing.assert_allclose(
        total, -np.einsum("mi,mj->ij", force, branch), rtol=1e-12, atol=1e-18
    )
    # static beads: stress = contact stress, pressure = -tr/3
    np.testing.assert_allclose(
        ds.pressure.values[a, c], np.trace(np.outer(force[0], branch[0])) / 3 / V[a, c], rtol=1e-12
    )


def test_scene_parameters_and_frames(tmp_path):
    path = tmp_path / "long.h5"
    _contact_trajectory(path, n_frames=20)
    ds = granflow.open(path, frames=slice(5, 15, 5), bin_size=4.0)
    assert list(ds.frame.values) == [5, 10]
    np.testing.assert_allclose(ds.time.values, [0.05, 0.10])
    assert list(ds.step.values) == [500, 1000]
    for key, val in drum_parameters().items():
        np.testing.assert_array_equal(ds.attrs[key], val)
    # the scene JSON stays in the file (granflow.readers.scene reads it): attrs stay small
    assert "scene" not in ds.attrs
    np.testing.assert_allclose(np.diff(ds.x.values), 4.0 * DIAMETER)
    assert ds.inside.values.any() and not ds.inside.values.all()
    # the xarray route is the same thing
    ds2 = xr.open_dataset(path, engine="granflow", frames=slice(5, 15, 5), bin_size=4.0)
    xr.testing.assert_identical(ds.load(), ds2.load())


def test_dask_distributed_equals_serial(tmp_path):
    from dask.distributed import Client, LocalCluster

    path = tmp_path / "d.h5"
    _contact_trajectory(path, n_frames=6, n=40)
    serial = granflow.open(path).load()
    lazy = granflow.open(path, chunks={"time": 2})
    import dask.array as da

    assert isinstance(lazy["pressure"].data, da.Array)
    assert lazy["pressure"].data.chunks[0] == (2, 2, 2)
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        Client(cluster),
    ):
        computed = lazy.compute()
        window_mean = lazy["moment_virial"].sum("time").compute()
    xr.testing.assert_identical(computed, serial)
    # a sum over chunks adds in another order than numpy's pairwise sum: round-off only
    np.testing.assert_allclose(
        window_mean.values,
        serial["moment_virial"].sum("time").values,
        rtol=1e-13,
        atol=1e-13 * np.abs(serial["moment_virial"]).max().item(),
    )


def test_missing_parameters_and_bad_options(tmp_path):
    rng = np.random.default_rng(2)
    pos, radius, mass = random_beads(rng, 10)
    path = write_trajectory(
        tmp_path / "bare.h5", pos[None], np.zeros((1, 10, 3)), radius, mass, parameters={}
    )
    with pytest.raises(
        MissingParameterError,
        match=r"bare\.h5: the file has no /parameters attribute 'bead_diameter' and "
        r"none was given.*Fix: granflow\.open\('bare\.h5', bead_diameter=\.\.\.\) in m",
    ):
        granflow.open(path)
    with pytest.raises(MissingParameterError, match=r"'particle_density' and none was given"):
        granflow.open(path, bead_diameter=DIAMETER)
    with pytest.raises(
        MissingParameterError, match=r"bead_diameter = -1.0; expected a positive number in m"
    ):
        granflow.open(path, bead_diameter=-1.0, particle_density=DENSITY)
    with pytest.raises(ValueError, match=r"method='lsq'; expected 'full'"):
        granflow.open(path, bead_diameter=DIAMETER, particle_density=DENSITY, method="lsq")
    with pytest.raises(ValueError, match=r"kinetic_stress='bin'; expected 'mean'"):
        granflow.open(path, bead_diameter=DIAMETER, particle_density=DENSITY, kinetic_stress="bin")
    with pytest.raises(ValueError, match=r"shear_rate='xz'; expected 'in_plane'"):
        granflow.open(path, bead_diameter=DIAMETER, particle_density=DENSITY, shear_rate="xz")
    # no drum, no period: the grid covers the beads of frame 0, with a note
    ds = granflow.open(path, bead_diameter=DIAMETER, particle_density=DENSITY)
    assert "no drum in /parameters" in ds.attrs["notes"]
    assert int(ds["bead_count"].sum()) == 10
    np.testing.assert_allclose(
        (ds.packing_fraction * ds.bin_volume).sum().item(), 10 * np.pi / 6 * DIAMETER**3, rtol=1e-10
    )


def test_foreign_mdanalysis_file_opens_with_notes(tmp_path):
    import MDAnalysis as mda
    from MDAnalysis.coordinates.H5MD import H5MDWriter

    rng = np.random.default_rng(5)
    n, T = 300, 2
    u0 = mda.Universe.empty(n, trajectory=True, velocities=True, forces=True)
    path = tmp_path / "mda.h5md"
    units = dict(
        timeunit="ps",
        lengthunit="Angstrom",
        velocityunit="Angstrom/ps",
        forceunit="kJ/(mol*Angstrom)",
    )
    pos_A = []
    with H5MDWriter(str(path), n, velocities=True, forces=True, **units) as w:
        for t in range(T):
            u0.trajectory.ts.positions = rng.uniform(0, 100, (n, 3))
            u0.trajectory.ts.velocities = np.tile([3.0, 0.0, -1.0], (n, 1))  # A/ps
            u0.trajectory.ts.forces = np.zeros((n, 3))
            u0.trajectory.ts.dimensions = [100.0, 100.0, 100.0, 90, 90, 90]
            u0.trajectory.ts.time = 2.0 * t
            u0.trajectory.ts.frame = t
            pos_A.append(u0.trajectory.ts.positions.astype(np.float64))
            w.write(u0.atoms)
    with pytest.raises(MissingParameterError, match=r"no /parameters attribute 'bead_diameter'"):
        granflow.open(path)
    d = 4e-10  # an "atomic" bead, 4 Angstrom
    ds = granflow.open(path, bead_diameter=d, particle_density=DENSITY)
    check_contract(
        ds,
        expect_absent=(
            "stress_contact",
            "stress",
            "pressure",
            "shear_stress",
            "inertial_number",
            "friction",
            "coaxiality",
        ),
    )
    notes = ds.attrs["notes"]
    assert "no contacts were stored" in notes and "no particle radii" not in notes
    # the given diameter is every bead's diameter: packing fraction from it, and said so
    assert "radii: the file has none; every bead has the given bead_diameter" in notes
    f0 = ds.isel(time=0).load()
    np.testing.assert_allclose(
        (f0.packing_fraction * f0.bin_volume).sum().item(), n * np.pi / 6 * d**3, rtol=1e-6
    )
    assert "masses: the file has none" in notes
    np.testing.assert_allclose(ds.time.values, [0.0, 2e-12])
    f = ds.isel(time=1).load()
    occupied = f["bead_count"].values > 0
    np.testing.assert_allclose(
        f.velocity.values[occupied],
        np.broadcast_to([300.0, 0.0, -100.0], (occupied.sum(), 3)),
        rtol=1e-6,
    )
    m = DENSITY * np.pi / 6 * d**3
    np.testing.assert_allclose((f.density * f.bin_volume).sum().item(), n * m, rtol=1e-10)
    np.testing.assert_allclose(f.attrs["grid_length_y"], 100e-10, rtol=1e-6)


def test_file_without_complete_frames_opens_empty(tmp_path):
    path = linear_flow_trajectory(tmp_path / "killed.h5", n_frames=2, n=10)
    with h5py.File(path, "r+") as f:
        f["particles/beads/position/step"].resize((0,))
    for chunks in (None, {"time": 2}):
        ds = granflow.open(path, chunks=chunks)
        assert ds.sizes["time"] == 0
        assert ds["density"].values.shape == (0, ds.sizes["x"], ds.sizes["z"])


def test_small_cache_warns_and_stays_correct(tmp_path):
    path = tmp_path / "long.h5"
    _contact_trajectory(path, n_frames=40)
    ref = granflow.open(path).load()
    ds = granflow.open(path, cache_bytes=1)  # holds no frame
    fs = _fs(ds)
    with pytest.warns(
        gr.FieldCacheWarning,
        match=r"frames are being binned again because the field cache .*Fix: open with chunks=\{'time': 10\}",
    ):
        small = ds.load()
    xr.testing.assert_identical(small, ref)
    assert fs.n_binned > 40  # the price the warning names
    assert len(fs._cache) == 0
    # with the default cache each frame is binned once even though variables load one by one
    ds = granflow.open(path)
    fs = _fs(ds)
    ds.load()
    assert fs.n_binned == 40


@pytest.mark.slow
def test_dask_distributed_processes_equal_serial(tmp_path):
    """Two worker processes: the FieldSource pickles by name and options and reopens."""
    from dask.distributed import Client, LocalCluster

    path = tmp_path / "d.h5"
    _contact_trajectory(path, n_frames=6, n=40)
    serial = granflow.open(path).load()
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster),
    ):
        computed = granflow.open(path, chunks={"time": 1}).compute()
    xr.testing.assert_identical(computed, serial)


def test_drum_without_period_and_explicit_extent(tmp_path):
    rng = np.random.default_rng(4)
    pos, radius, mass = random_beads(rng, 50)
    params = drum_parameters()
    del params["period"]
    path = write_trajectory(
        tmp_path / "closed.h5",
        pos[None],
        np.zeros((1, 50, 3)),
        radius,
        mass,
        parameters=params,
        boundary=("none", "none", "none"),
    )
    ds = granflow.open(path)
    ly = pos[:, 1].max() - pos[:, 1].min() + DIAMETER
    np.testing.assert_allclose(ds.attrs["grid_length_y"], ly, rtol=1e-12)
    assert "no period, bins span the y extent" in ds.attrs["notes"]
    np.testing.assert_allclose(ds.bin_volume.values, (2.5 * DIAMETER) ** 2 * ly, rtol=1e-9)
    ds = granflow.open(path, extent=((-0.03, 0.03), (-0.02, 0.025)))
    assert ds.attrs["grid_x_edges"][0] == -0.03 and ds.attrs["grid_z_edges"][0] == -0.02
    assert ds.attrs["grid_x_edges"][-1] >= 0.03 and ds.attrs["grid_z_edges"][-1] >= 0.025
    assert int(ds["bead_count"].sum()) == 50
    with pytest.raises(
        ValueError, match=r"extent=3; expected \(\(xmin, xmax\), \(zmin, zmax\)\) in m"
    ):
        granflow.open(path, extent=3)


def test_xarray_guesses_the_engine(tmp_path):
    path = linear_flow_trajectory(tmp_path / "g.h5", n_frames=1, n=20)
    assert xr.backends.plugins.guess_engine(str(path)) == "granflow"
    ds = xr.open_dataset(path)
    assert int(ds["bead_count"].sum()) == 20


def test_streaming_frames_holds_one_frame(tmp_path):
    """ds.isel(time=t).load() frame after frame: each frame binned once, cache stays O(1)."""
    path = tmp_path / "long.h5"
    _contact_trajectory(path, n_frames=30)
    ds = granflow.open(path)
    fs = _fs(ds)
    ref = granflow.open(path).load()
    peak = 0
    for t in range(30):
        frame = ds.isel(time=t).load()
        peak = max(peak, len(fs._cache))
        xr.testing.assert_identical(frame, ref.isel(time=t))
    assert fs.n_binned == 30 and peak <= 1 and fs._cached == 0


def test_contact_indices_as_stored_bin_as_the_int64_ones(tmp_path):
    """The fields' reader keeps the file's int32 bead indices (no widening copy): the same
    indices as read_contacts' int64 ones, and the same moments bit for bit."""
    from granflow.fields import frame_moments
    from granflow.h5md import H5MDSource

    path = tmp_path / "c.h5"
    _contact_trajectory(path, n_frames=3, n=40)
    lazy = granflow.open(path)
    fs = _fs(lazy)
    ds = lazy.load()
    with H5MDSource(path) as src:
        for t in range(3):
            wide, stored = src.read_contacts(t), src._read_contacts(t, widen=False)
            assert wide.pairs.dtype == np.int64 and stored.pairs.dtype == np.int32
            np.testing.assert_array_equal(stored.pairs, wide.pairs)
            x = src.read_frame(t)
            ref = frame_moments(
                fs.grid,
                x["position"],
                x["velocity"],
                fs.radius,
                fs.mass,
                pairs=wide.pairs,
                pair_force=wide.force,
                pair_branch=wide.branch,
                period=fs.period,
            )
            for name, value in ref.items():
                np.testing.assert_array_equal(ds[f"moment_{name}"].values[t], value)


def _held_bytes(fs) -> int:
    """Memory the frame cache keeps alive: its arrays' distinct base arrays."""
    bases = {}
    for entry in fs._cache.values():
        for a in entry.values():
            while a.base is not None:
                a = a.base
            bases[id(a)] = a
    return sum(a.nbytes for a in bases.values())


@pytest.mark.parametrize("held", [2.5, 7, 20])
def test_cache_of_block_views_gives_the_same_fields_within_its_budget(tmp_path, held):
    """Frames cached as views of their block: the same values as loading at once, and no
    more memory kept than the cache accounts for (a block that lost frames to the budget
    does not stay alive through the frames it still has)."""
    path = tmp_path / "long.h5"
    _contact_trajectory(path, n_frames=40)
    ref = granflow.open(path).load()
    budget = int(held * _fs(granflow.open(path)).frame_bytes)
    ds = granflow.open(path, cache_bytes=budget)
    fs = _fs(ds)
    with pytest.warns(gr.FieldCacheWarning):
        for name in ds.data_vars:  # variable by variable, backwards in time
            got = ds[name].isel(time=slice(None, None, -1)).values
            np.testing.assert_array_equal(got, ref[name].values[::-1])
            assert _held_bytes(fs) <= fs._cached == len(fs._cache) * fs.frame_bytes <= budget
    xr.testing.assert_identical(granflow.open(path, cache_bytes=budget).load(), ref)


def test_positions_read_at_open_are_binned_without_a_second_read(tmp_path, monkeypatch):
    """Frame 0 (the grid's extent, no drum here) and the last frame (beads outside the
    grid) are read at open; their binning reuses those positions, with the same fields
    as reading them again."""
    from granflow.h5md import H5MDSource

    params = drum_parameters()
    del params["drum_radius"]
    rng = np.random.default_rng(5)
    T, n = 4, 30
    pos = np.stack([random_beads(rng, n)[0] for _ in range(T)])
    _, radius, mass = random_beads(rng, n)
    path = write_trajectory(
        tmp_path / "box.h5", pos, rng.normal(size=pos.shape), radius, mass, parameters=params
    )
    reads = []
    real_read = H5MDSource.read
    monkeypatch.setattr(
        H5MDSource, "read", lambda self, e, t: reads.append((e, t)) or real_read(self, e, t)
    )
    ds = granflow.open(path)
    fs = _fs(ds)
    assert sorted(reads) == [("position", 0), ("position", T - 1)]
    loaded = ds.load()
    assert sorted(reads) == sorted(
        [("position", t) for t in range(T)] + [("velocity", t) for t in range(T)]
    )
    assert fs.source.n_frame_reads == T and not fs._positions_read
    again = granflow.open(path)
    _fs(again)._positions_read.clear()  # every frame read when it is binned
    xr.testing.assert_identical(loaded, again.load())
