"""``granflow.open(universe)``: fields of an MDAnalysis Universe against the converted file.

The Universe of the committed LAMMPS dump (tests/data/lammps, 174 beads, 3 frames) is
read by MDAnalysis's own LAMMPSDUMP reader, which stores positions and velocities as
float32: the fields agree with those of the converted (float64) file to float32 round-off,
a few 1e-7 of each field's largest value, and not better.
"""

from __future__ import annotations

import os
import pickle
import warnings

import MDAnalysis as mda
import numpy as np
import pytest

import granflow
from granflow.errors import MissingDataError, MissingParameterError, UnitError
from granflow.readers import lammps
from granflow.readers.lammps import ForceBalanceWarning

DATA = os.path.join(os.path.dirname(__file__), "..", "data", "lammps")
SI_ATOMS = os.path.join(DATA, "atoms.si.dump")
SI_CONTACTS = os.path.join(DATA, "contacts.si.dump.gz")
CGS_ATOMS = os.path.join(DATA, "atoms.cgs.dump.gz")
CGS_CONTACTS = os.path.join(DATA, "contacts.cgs.dump.gz")
WALL = ["f_wall[1]", "f_wall[2]", "f_wall[3]", "f_wall[4]"]
KINETIC = ("density", "packing_fraction", "velocity", "stress_kinetic", "velocity_gradient")
FLOAT32 = 1e-6  # relative to a field's largest value: float32 positions and velocities


def _universe(path=SI_ATOMS, columns=("radius", *WALL), **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # MDAnalysis: "Guessed all Masses" etc.
        return mda.Universe(
            path,
            format="LAMMPSDUMP",
            topology_format="LAMMPSDUMP",
            additional_columns=list(columns),
            **kw,
        )


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    out = tmp_path_factory.mktemp("universe") / "si.h5"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ForceBalanceWarning)
        lammps.convert(
            SI_ATOMS,
            out,
            contacts=SI_CONTACTS,
            dt=5e-6,
            preset="lammps",
            drum_radius=0.018,
            gravity=9.81,
        )
    return granflow.open(out)


def _assert_fields_match(a, b, names, tol=FLOAT32):
    assert a.sizes == b.sizes
    for name in names:
        x, y = a[name].values, b[name].values
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=name)
        scale = np.nanmax(np.abs(x))
        assert scale > 0, name
        np.testing.assert_allclose(y, x, rtol=0, atol=tol * scale, equal_nan=True, err_msg=name)


def test_kinetic_fields_match_the_converted_file(converted):
    ds = granflow.open(_universe(dt=5e-6), units="si", drum_radius=0.018)
    _assert_fields_match(converted, ds, KINETIC)
    np.testing.assert_array_equal(ds.step.values, [2000, 2200, 2400])
    np.testing.assert_allclose(ds.time.values, converted.time.values, rtol=1e-15)
    # the drum stays centred: MDAnalysis moved the box corner to the origin, granflow back
    assert ds.attrs["period"] == pytest.approx(0.012) and ds.attrs["drum_radius"] == 0.018
    assert (ds["bead_count"].sum(("x", "z")) == 174).all()
    # no contacts dump: the contact fields are absent, not zero
    assert "stress_contact" not in ds


def test_contact_stress_matches_with_the_contacts_dump(converted):
    u = _universe(dt=5e-6)
    ds = granflow.open(u, units="si", drum_radius=0.018, contacts=SI_CONTACTS)
    assert ds.attrs["wall_contacts_in_stress"] == 1
    _assert_fields_match(converted, ds, KINETIC + ("stress_contact", "pressure"))
    # frames asked out of order (the contacts dump is rewound) give the same records
    again = granflow.open(u, units="si", drum_radius=0.018, contacts=SI_CONTACTS)
    np.testing.assert_array_equal(
        again.stress_contact.isel(time=[2, 0]).values, ds.stress_contact.values[[2, 0]]
    )


def test_total_contact_virial_of_the_universe():
    """sum over bins of sigma_c V = -sum f (x) b of the records the adapter gives."""
    from granflow.readers._universe_source import UniverseSource

    u = _universe(dt=5e-6)
    src = UniverseSource(u, units="si", drum_radius=0.018, contacts=SI_CONTACTS)
    ds = granflow.open(u, units="si", drum_radius=0.018, contacts=SI_CONTACTS)
    total = (ds.stress_contact * ds.bin_volume).sum(("x", "z")).values
    for t in range(3):
        c = src.read_contacts(t)
        assert c.n_pairs > 200 and c.n_wall > 20
        assert np.all(c.pairs[:, 0] < c.pairs[:, 1])
        virial = np.einsum("mi,mj->ij", c.force, c.branch) + np.einsum(
            "mi,mj->ij", c.wall_force, c.wall_branch
        )
        np.testing.assert_allclose(total[t], -virial, rtol=1e-9, atol=1e-12 * np.abs(virial).max())


def test_cgs_universe_gives_the_si_fields(converted):
    u = _universe(CGS_ATOMS, columns=("diameter", *WALL), dt=5e-6)
    ds = granflow.open(
        u, units="cgs", drum_radius=0.018, contacts=CGS_CONTACTS, particle_density=2500.0
    )
    assert ds.attrs["bead_diameter"] == pytest.approx(0.003, rel=1e-12)
    # the twins drift apart by ~1e-6 over the run (tests/readers/test_lammps.py)
    _assert_fields_match(
        converted.isel(time=slice(0, 2)),
        ds.isel(time=slice(0, 2)),
        KINETIC + ("stress_contact",),
        tol=1e-4,
    )


def test_bead_diameter_gives_the_exact_packing_fraction(converted):
    u = _universe(columns=(), dt=5e-6)
    ds = granflow.open(u, units="si", drum_radius=0.018, bead_diameter=0.003)
    _assert_fields_match(converted, ds, ("packing_fraction", "density"))
    assert "bead_diameter" in ds.attrs["import_notes"]
    bare = granflow.open(
        u, units="si", drum_radius=0.018, bead_diameter=0.003, particle_density=2500.0
    )
    assert "packing_fraction" in bare


def test_a_trr_universe_in_angstrom_and_ps(tmp_path, converted):
    """Any format: the beads written to TRR (nm, ps) by MDAnalysis read back in SI."""
    src = _universe(dt=5e-6)
    lo = np.array([-0.018, 0.0, -0.018])
    u = mda.Universe.empty(174, trajectory=True, velocities=True)
    path = str(tmp_path / "beads.trr")
    with mda.Writer(path, n_atoms=174) as w:
        for ts in src.trajectory:
            u.trajectory.ts.positions = (ts.positions.astype(np.float64) + lo) * 1e10  # m -> A
            u.trajectory.ts.velocities = ts.velocities.astype(np.float64) * 1e-2  # m/s -> A/ps
            u.trajectory.ts.time = ts.time * 1e12  # s -> ps
            u.trajectory.ts.data["step"] = ts.data["step"]
            u.trajectory.ts.dimensions = [0.036e10, 0.012e10, 0.036e10, 90, 90, 90]
            w.write(u)
    trr = mda.Universe.empty(174, trajectory=False)
    trr.load_new(path, format="TRR")
    ds = granflow.open(
        trr, drum_radius=0.018, period=0.012, bead_diameter=0.003, particle_density=2500.0
    )
    _assert_fields_match(converted, ds, KINETIC)
    np.testing.assert_allclose(ds.time.values, converted.time.values, rtol=1e-6)
    with pytest.raises(
        UnitError,
        match=r"beads\.trr: units='si', but MDAnalysis's TRR reader "
        r"converts its numbers itself.*drop units=",
    ):
        granflow.open(
            trr, units="si", drum_radius=0.018, bead_diameter=0.003, particle_density=2500.0
        )


def test_dask_chunks_and_pickling(converted):
    u = _universe(dt=5e-6)
    ds = granflow.open(u, units="si", drum_radius=0.018, contacts=SI_CONTACTS, chunks={"time": 2})
    assert ds.density.chunks[0] == (2, 1)
    _assert_fields_match(converted, ds.compute(), ("density", "stress_contact"))
    from granflow.readers._universe_source import UniverseSource

    src = pickle.loads(
        pickle.dumps(UniverseSource(u, units="si", contacts=SI_CONTACTS, drum_radius=0.018))
    )
    assert src.read_contacts(1).n_pairs > 200


# ------------------------------------------------------------------ refusals
def test_lammpsdump_without_units_is_refused():
    with pytest.raises(
        UnitError,
        match=r"atoms\.si\.dump: MDAnalysis's LAMMPSDUMP reader does not "
        r"convert units .*lengthunit= and timeunit= are ignored.*granflow does not "
        r"guess\. Fix: granflow\.open\(u, units='si'\)",
    ):
        granflow.open(_universe(dt=5e-6), drum_radius=0.018)
    with pytest.raises(UnitError, match=r"units='metal' is not supported.*'si', 'cgs'"):
        granflow.open(_universe(dt=5e-6), units="metal", drum_radius=0.018)


def test_lammpsdump_without_dt_is_refused():
    with pytest.raises(
        MissingParameterError,
        match=r"atoms\.si\.dump: the Universe's reader has "
        r"no time step.*MDAnalysis\.Universe\(\.\.\., dt=DT\) or granflow\.open\(u, "
        r"dt=DT\)",
    ):
        granflow.open(_universe(), units="si", drum_radius=0.018)
    ds = granflow.open(_universe(), units="si", dt=5e-6, drum_radius=0.018)
    np.testing.assert_allclose(ds.time.values, [0.01, 0.011, 0.012])


def test_wall_columns_not_read_by_mdanalysis_are_named():
    u = _universe(columns=("radius",), dt=5e-6)
    with pytest.raises(
        MissingDataError,
        match=r"atoms\.si\.dump: the Universe's timesteps have no "
        r"'f_wall\[1\]'.*additional_columns=\['f_wall\[1\]'",
    ):
        granflow.open(
            u,
            units="si",
            drum_radius=0.018,
            contacts=SI_CONTACTS,
            wall_columns={"flag": "f_wall[1]", "force": ("f_wall[2]", "f_wall[3]", "f_wall[4]")},
        )


def test_universe_options_on_a_file_are_refused(converted):
    with pytest.raises(TypeError, match=r"\['contacts'\] apply to an MDAnalysis Universe only"):
        granflow.open(converted.attrs["source"], contacts=SI_CONTACTS)


def test_liggghts_universe_with_its_wall_dump(tmp_path):
    """The LIGGGHTS preset: pairs and mesh-wall contacts from two dump locals."""
    lig = os.path.join(DATA, "liggghts")
    files = dict(contacts=os.path.join(lig, "pairs.liggghts.dump.gz"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ForceBalanceWarning)
        out = lammps.convert(
            os.path.join(lig, "atoms.liggghts.dump.gz"),
            tmp_path / "l.h5",
            wall_contacts=os.path.join(lig, "walls.liggghts.dump.gz"),
            dt=5e-6,
            preset="liggghts",
            drum_radius=0.018,
            gravity=9.81,
            **files,
        )
    u = _universe(os.path.join(lig, "atoms.liggghts.dump.gz"), columns=("radius",), dt=5e-6)
    ds = granflow.open(
        u,
        units="si",
        drum_radius=0.018,
        preset="liggghts",
        wall_dump=os.path.join(lig, "walls.liggghts.dump.gz"),
        **files,
    )
    ref = granflow.open(out)
    assert ds.attrs["wall_contacts_in_stress"] == 1
    # the boundary is f f f: no period, so both grids span the beads' y extent
    _assert_fields_match(
        ref, ds, ("density", "packing_fraction", "velocity", "stress_kinetic", "stress_contact")
    )
    # edge bins of this bed hold a few beads nearly in a plane: their least-squares L
    # amplifies the float32 rounding of the positions (5e-4 of the largest L at most)
    _assert_fields_match(ref, ds, ("velocity_gradient",), tol=2e-3)


def test_granflow_universe_is_si_already(converted):
    """granflow's own MDAnalysis reader is in m and s: no conversion, no units= needed."""
    from granflow.readers import universe

    u = universe(converted.attrs["source"])
    ds = granflow.open(u, drum_radius=0.018, period=0.012)
    _assert_fields_match(converted, ds, KINETIC)
    with pytest.raises(UnitError, match=r"units='si', but MDAnalysis's GRANFLOW reader"):
        granflow.open(u, units="si", drum_radius=0.018, period=0.012)


def test_a_universe_in_memory_must_state_its_units(converted):
    u = _universe(dt=5e-6)
    u.transfer_to_memory()
    with pytest.raises(
        UnitError,
        match=r"a Universe in memory .* keeps no record of its "
        r"source's units.*units='mdanalysis'",
    ):
        granflow.open(u, drum_radius=0.018)
