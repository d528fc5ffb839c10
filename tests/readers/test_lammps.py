"""The LAMMPS importer on dumps made by LAMMPS itself (tests/data/lammps, 174-bead drum).

The fixtures are three frames of a rotating drum, every 200 steps; the first is the set-up
frame of the dumping run, where LAMMPS's dumped forces and its pair/local records were
computed from the same state. The cgs twin starts from the si run's state rewritten in cgs
digit for digit, so both describe one flow (they drift apart by ~1e-6 over 2000 steps).
"""

from __future__ import annotations

import gzip
import os
import shutil
import subprocess
import warnings

import h5py
import numpy as np
import pytest

import granflow
from granflow.errors import MissingDataError, TrajectoryError, UnitError
from granflow.readers import lammps
from granflow.readers.lammps import DumpError, ForceBalanceWarning

from .converted import assert_contact_virial, converted_frame

DATA = os.path.join(os.path.dirname(__file__), "..", "data", "lammps")
SI_ATOMS = os.path.join(DATA, "atoms.si.dump")
SI_CONTACTS = os.path.join(DATA, "contacts.si.dump.gz")
CGS_ATOMS = os.path.join(DATA, "atoms.cgs.dump.gz")
CGS_CONTACTS = os.path.join(DATA, "contacts.cgs.dump.gz")
CONTACTS = {
    "id1": "c_pid[1]",
    "id2": "c_pid[2]",
    "normal_force": ("c_pl[2]", "c_pl[3]", "c_pl[4]"),
    "tangential_force": ("c_pl[5]", "c_pl[6]", "c_pl[7]"),
}
WALL = {"flag": "f_wall[1]", "force": ("f_wall[2]", "f_wall[3]", "f_wall[4]")}
SI = dict(dt=5e-6, contact_columns=CONTACTS, wall_columns=WALL, drum_radius=0.018, gravity=9.81)
CGS = dict(SI, units="cgs", drum_radius=1.8, gravity=981.0, particle_density=2.5)
ROUND_OFF = 1e-9  # relative; the dumps print 13 significant digits


def _convert(atoms, out, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ForceBalanceWarning)
        return lammps.convert(atoms, out, **kw)


@pytest.fixture(scope="module")
def si_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("lammps") / "si.h5"
    return _convert(SI_ATOMS, out, contacts=SI_CONTACTS, **SI)


@pytest.fixture(scope="module")
def cgs_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("lammps") / "cgs.h5"
    return _convert(CGS_ATOMS, out, contacts=CGS_CONTACTS, **CGS)


def _record_sum(fr):
    n = fr["force"].shape[0]
    total = np.zeros((n, 3))
    bb, bw = fr["bead_bead"], fr["bead_wall"]
    np.add.at(total, bb["pairs"][:, 0], bb["force"])
    np.add.at(total, bb["pairs"][:, 1], -bb["force"])
    np.add.at(total, bw["bead"], bw["force"])
    return total


def _median_force(fr):
    return np.median(
        np.linalg.norm(np.concatenate([fr["bead_bead"]["force"], fr["bead_wall"]["force"]]), axis=1)
    )


@pytest.mark.parametrize("which", ["si", "cgs"])
def test_setup_frame_forces_balance_to_round_off(which, si_file, cgs_file):
    """Newton's third law and the wall: on the set-up frame, stored force = sum of records."""
    fr = converted_frame(si_file if which == "si" else cgs_file, 0)
    residual = np.abs(fr["force"] - _record_sum(fr)).max()
    assert residual < ROUND_OFF * _median_force(fr)
    assert fr["relative"][0] < ROUND_OFF
    # later frames: pair/local re-evaluated with end-of-step velocities, O(dt) off
    assert np.all(fr["relative"][1:] > 1e-3)
    assert fr["bead_bead"]["pairs"].shape[0] > 200 and fr["bead_wall"]["bead"].size > 20


def test_records_follow_the_layout(si_file):
    fr = converted_frame(si_file, 0)
    pairs, force, branch = (fr["bead_bead"][k] for k in ("pairs", "force", "branch"))
    assert np.all(pairs[:, 0] < pairs[:, 1])
    # repulsive normal part dominates: force on alpha points along x_alpha - x_beta
    assert np.mean(np.einsum("ij,ij->i", force, branch) > 0) > 0.95
    # touching pairs only, branch across the period by the minimum image
    with h5py.File(si_file) as f:
        r = f["particles/beads/radius"][:]
        period = f["parameters"].attrs["period"]
    dist = np.linalg.norm(branch, axis=1)
    assert np.all(dist <= r[pairs[:, 0]] + r[pairs[:, 1]])
    assert np.all(np.abs(branch[:, 1]) <= period / 2)
    # wall branches have the length of the bead centre's distance to the drum
    wb = fr["bead_wall"]["branch"]
    assert np.all(np.linalg.norm(wb, axis=1) <= r[fr["bead_wall"]["bead"]])


def test_total_contact_virial(si_file):
    """sum over bins of sigma_c V = -sum of f (x) b over pair and wall records, each frame."""
    ds = assert_contact_virial(si_file)
    assert ds.attrs["wall_contacts_in_stress"] == 1


def test_open_gives_the_beads_and_scene(si_file):
    ds = granflow.open(si_file)
    assert ds.sizes["time"] == 3
    np.testing.assert_array_equal(ds.step.values, [2000, 2200, 2400])
    np.testing.assert_allclose(ds.time.values, [0.01, 0.011, 0.012])
    assert ds.attrs["bead_diameter"] == pytest.approx(0.003)
    assert ds.attrs["particle_density"] == pytest.approx(2500.0)
    assert ds.attrs["period"] == pytest.approx(0.012)
    assert ds.attrs["drum_radius"] == pytest.approx(0.018)
    np.testing.assert_allclose(ds.attrs["gravity"], [0, 0, -9.81])
    assert (ds["bead_count"].sum(("x", "z")) == 174).all()
    mass = 174 * 2500.0 * np.pi * 0.003**3 / 6
    np.testing.assert_allclose((ds.density * ds.bin_volume).sum(("x", "z")), mass, rtol=1e-12)
    notes = ds.attrs["import_notes"]
    assert "force balance" in notes and "step 2000" in notes
    assert "atoms.si.dump" in ds.attrs["column_mapping"]


def test_cgs_twin_gives_the_same_si_fields(si_file, cgs_file):
    a, b = granflow.open(si_file), granflow.open(cgs_file)
    assert b.attrs["bead_diameter"] == pytest.approx(a.attrs["bead_diameter"], rel=1e-12)
    assert b.attrs["particle_density"] == pytest.approx(2500.0, rel=1e-12)
    np.testing.assert_allclose(b.attrs["gravity"], a.attrs["gravity"], rtol=1e-12)
    np.testing.assert_array_equal(a.time.values, b.time.values)
    for name in ("density", "packing_fraction", "velocity", "stress_kinetic", "stress_contact"):
        x, y = a[name].values, b[name].values
        frames = 2 if name == "stress_contact" else 3  # a contact starts in frame 2 of one twin
        scale = np.nanmax(np.abs(x))
        np.testing.assert_allclose(
            y[:frames], x[:frames], rtol=0, atol=1e-4 * scale, equal_nan=True, err_msg=name
        )


def test_wall_points_from_the_drum_match_lammps(tmp_path, si_file):
    """fix wall/gran/region's own contact points (columns 5-7) = projection on the drum."""
    wall = dict(WALL, point=("f_wall[5]", "f_wall[6]", "f_wall[7]"))
    out = _convert(SI_ATOMS, tmp_path / "p.h5", contacts=SI_CONTACTS, **dict(SI, wall_columns=wall))
    for t in range(3):
        np.testing.assert_allclose(
            converted_frame(out, t)["bead_wall"]["branch"],
            converted_frame(si_file, t)["bead_wall"]["branch"],
            rtol=0,
            atol=1e-12,
        )


def test_without_gravity_the_force_keeps_it(tmp_path, si_file):
    out = _convert(SI_ATOMS, tmp_path / "g.h5", contacts=SI_CONTACTS, **dict(SI, gravity=None))
    with h5py.File(out) as f, h5py.File(si_file) as g:
        assert bool(f["parameters"].attrs["force_includes_gravity"])
        assert not bool(g["parameters"].attrs["force_includes_gravity"])
        weight = g["particles/beads/mass"][:][:, None] * np.array([0, 0, -9.81])
        np.testing.assert_allclose(
            f["particles/beads/force/value"][0],
            g["particles/beads/force/value"][0] + weight,
            rtol=1e-12,
            atol=1e-18,
        )
        assert "include fix gravity" in f["parameters"].attrs["import_notes"]


def test_wrong_mapping_warns(tmp_path):
    """Forgetting the tangential part breaks the balance even on the set-up frame."""
    cc = {k: v for k, v in CONTACTS.items() if k != "tangential_force"}
    with pytest.warns(ForceBalanceWarning, match=r"atoms\.si\.dump: the per-bead force balance"):
        lammps.convert(
            SI_ATOMS, tmp_path / "w.h5", contacts=SI_CONTACTS, **dict(SI, contact_columns=cc)
        )


def test_preset_and_drum_axis(tmp_path, si_file):
    out = _convert(
        SI_ATOMS,
        tmp_path / "p.h5",
        contacts=SI_CONTACTS,
        dt=5e-6,
        drum_radius=0.018,
        gravity=9.81,
        preset="lammps",
    )
    with h5py.File(out) as f, h5py.File(si_file) as g:
        np.testing.assert_array_equal(
            f["contacts/bead_bead/force"][:], g["contacts/bead_bead/force"][:]
        )


# ------------------------------------------------------------------ bad input
def _frames_text(path):
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt") as f:
        text = f.read()
    parts = text.split("ITEM: TIMESTEP\n")[1:]
    return ["ITEM: TIMESTEP\n" + p for p in parts]


def _write(path, frames):
    path.write_text("".join(frames))
    return str(path)


def _assert_clean(tmp_path, out):
    assert not os.path.exists(out)
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".partial")]


def test_unsupported_units(tmp_path):
    with pytest.raises(
        UnitError, match=r"atoms\.si\.dump: units='metal' is not supported.*'si', 'cgs'"
    ):
        lammps.convert(SI_ATOMS, tmp_path / "o.h5", **dict(SI, units="metal"))
    _assert_clean(tmp_path, tmp_path / "o.h5")


def test_missing_mapped_column(tmp_path):
    cc = dict(CONTACTS, tangential_force=("c_pl[5]", "c_pl[6]", "c_pl[9]"))
    out = tmp_path / "o.h5"
    with pytest.raises(
        MissingDataError,
        match=r"contacts\.si\.dump\.gz: frame 0 \(step 2000\) has no "
        r"column 'c_pl\[9\]' \(contact_columns force\).*Name the dump local's columns",
    ):
        lammps.convert(SI_ATOMS, out, contacts=SI_CONTACTS, **dict(SI, contact_columns=cc))
    _assert_clean(tmp_path, out)
    wc = dict(WALL, flag="f_wallx[1]")
    with pytest.raises(MissingDataError, match=r"no column 'f_wallx\[1\]' \(wall_columns flag\)"):
        lammps.convert(SI_ATOMS, out, **dict(SI, wall_columns=wc))


def test_missing_atom_ids(tmp_path):
    frames = _frames_text(SI_ATOMS)
    lines = frames[1].splitlines(keepends=True)
    lines[3] = "173\n"
    dropped = lines.pop(9).split()[0]  # the first atom row
    frames[1] = "".join(lines)
    atoms = _write(tmp_path / "atoms.dump", frames)
    out = tmp_path / "o.h5"
    with pytest.raises(
        DumpError,
        match=rf"atoms\.dump: frame 1 \(step 2200\): 1 atom id\(s\) of the "
        rf"first frame are missing \(first: {dropped}\).*thermo_modify lost error",
    ):
        lammps.convert(atoms, out, **SI)
    _assert_clean(tmp_path, out)


def test_contact_names_unknown_id(tmp_path):
    frames = _frames_text(SI_CONTACTS)
    lines = frames[0].splitlines(keepends=True)
    words = lines[9].split()
    words[1] = "9999"
    lines[9] = " ".join(words) + "\n"
    frames[0] = "".join(lines)
    contacts = _write(tmp_path / "contacts.dump", frames)
    out = tmp_path / "o.h5"
    with pytest.raises(
        DumpError,
        match=r"contacts\.dump: frame 0 \(step 2000\): 1 contact\(s\) name "
        r"atom ids .* \(first: c_pid\[2\] = 9999\)",
    ):
        lammps.convert(SI_ATOMS, out, contacts=contacts, **SI)
    _assert_clean(tmp_path, out)


def test_steps_going_backwards(tmp_path):
    frames = _frames_text(SI_ATOMS)
    atoms = _write(tmp_path / "atoms.dump", [frames[1], frames[0]])
    out = tmp_path / "o.h5"
    with pytest.raises(
        DumpError,
        match=r"atoms\.dump: frame 1 \(line 184\) is at step 2000, not "
        r"after the previous frame's step 2200.*two runs appended",
    ):
        lammps.convert(atoms, out, **SI)
    _assert_clean(tmp_path, out)


def test_no_radius_column(tmp_path):
    frames = [f.replace(" radius ", " q ") for f in _frames_text(SI_ATOMS)]
    atoms = _write(tmp_path / "atoms.dump", frames)
    with pytest.raises(
        MissingDataError,
        match=r"atoms\.dump: frame 0 \(step 2000\) has no 'radius' nor "
        r"'diameter' column.*add 'radius'",
    ):
        lammps.convert(atoms, tmp_path / "o.h5", **SI)


def test_no_mass_needs_density(tmp_path):
    frames = [f.replace(" mass ", " q ") for f in _frames_text(SI_ATOMS)]
    atoms = _write(tmp_path / "atoms.dump", frames)
    with pytest.raises(
        MissingDataError, match=r"no 'mass' column and particle_density was not given"
    ):
        lammps.convert(atoms, tmp_path / "o.h5", **SI)


def test_truncated_last_frame_is_dropped(tmp_path):
    frames = _frames_text(SI_ATOMS)
    atoms = _write(tmp_path / "atoms.dump", frames[:2] + [frames[2][: len(frames[2]) // 2]])
    out = _convert(atoms, tmp_path / "o.h5", contacts=SI_CONTACTS, **SI)
    with h5py.File(out) as f:
        assert f["particles/beads/position/step"][:].tolist() == [2000, 2200]
        notes = f["parameters"].attrs["import_notes"]
    assert "frame 2 (step 2400, line 367) is cut off" in notes and "dropped" in notes


def test_contacts_not_at_the_atoms_steps(tmp_path):
    frames = _frames_text(SI_CONTACTS)
    contacts = _write(tmp_path / "contacts.dump", [frames[0], frames[2]])
    with pytest.raises(
        DumpError,
        match=r"contacts\.dump: has no frame at step 2200 .*the next is at "
        r"step 2400",
    ):
        lammps.convert(SI_ATOMS, tmp_path / "o.h5", contacts=contacts, **SI)


def test_existing_output_is_kept(tmp_path):
    out = tmp_path / "o.h5"
    out.write_text("precious")
    with pytest.raises(FileExistsError, match="overwrite=True"):
        lammps.convert(SI_ATOMS, out, **SI)
    assert out.read_text() == "precious"


def test_errors_are_trajectory_errors():
    assert issubclass(DumpError, TrajectoryError) and issubclass(DumpError, ValueError)


# ------------------------------------------------------------------ LAMMPS itself
@pytest.mark.slow
@pytest.mark.skipif(
    shutil.which("lmp") is None, reason="LAMMPS (Debian package lammps) not installed"
)
def test_regenerated_fixtures_balance(tmp_path):
    script = os.path.join(DATA, "..", "make_lammps_fixtures.sh")
    subprocess.run(["bash", script, str(tmp_path)], check=True, capture_output=True)
    out = _convert(
        str(tmp_path / "atoms.si.dump"),
        tmp_path / "si.h5",
        contacts=str(tmp_path / "contacts.si.dump.gz"),
        **SI,
    )
    fr = converted_frame(out, 0)
    assert np.abs(fr["force"] - _record_sum(fr)).max() < ROUND_OFF * _median_force(fr)


# ------------------------------------------------------------------ command line
def test_cli_convert_matches_the_function(tmp_path, cgs_file):
    from granflow.cli import main

    out = tmp_path / "cli.h5"
    rc = main(
        [
            "convert",
            "lammps",
            CGS_ATOMS,
            "--contacts",
            CGS_CONTACTS,
            "--dt",
            "5e-6",
            "--units",
            "cgs",
            "--contact-columns",
            "id1=c_pid[1],id2=c_pid[2],normal_force=c_pl[2:4],tangential_force=c_pl[5:7]",
            "--wall-columns",
            "flag=f_wall[1],force=f_wall[2:4]",
            "--drum-radius",
            "1.8",
            "--gravity",
            "981",
            "--particle-density",
            "2.5",
            "-q",
            "-o",
            str(out),
        ]
    )
    assert rc == 0
    with h5py.File(out) as f, h5py.File(cgs_file) as g:
        for name in (
            "particles/beads/force/value",
            "contacts/bead_bead/force",
            "contacts/bead_wall/branch",
        ):
            np.testing.assert_array_equal(f[name][:], g[name][:])


def test_cli_refusals_name_the_fix(tmp_path, capsys):
    from granflow.cli import main
    from granflow.readers._convert_cli import parse_columns

    assert parse_columns("id1=a[1],force=c_pl[2:4]") == {
        "id1": "a[1]",
        "force": ("c_pl[2]", "c_pl[3]", "c_pl[4]"),
    }
    assert (
        main(
            [
                "convert",
                "lammps",
                SI_ATOMS,
                "--dt",
                "5e-6",
                "--units",
                "real",
                "-o",
                str(tmp_path / "o.h5"),
            ]
        )
        == 1
    )
    assert "units='real' is not supported" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(
            [
                "convert",
                "lammps",
                SI_ATOMS,
                "--dt",
                "1",
                "--wall-columns",
                "force=f_wall[2]",
                "-o",
                str(tmp_path / "o.h5"),
            ]
        )


# ------------------------------------------------------------------ LIGGGHTS
LIG = os.path.join(DATA, "liggghts")
LIG_FILES = dict(
    contacts=os.path.join(LIG, "pairs.liggghts.dump.gz"),
    wall_contacts=os.path.join(LIG, "walls.liggghts.dump.gz"),
)
LIG_ATOMS = os.path.join(LIG, "atoms.liggghts.dump.gz")
PRESET_WALL_LIG = lammps.PRESETS["liggghts"]["wall_columns"]


@pytest.fixture(scope="module")
def lig_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("liggghts") / "lig.h5"
    return _convert(
        LIG_ATOMS, out, dt=5e-6, preset="liggghts", drum_radius=0.018, gravity=9.81, **LIG_FILES
    )


def test_liggghts_preset_conventions_balance(lig_file, tmp_path):
    """pair/gran/local's force is on id1, wall/gran/local's on the atom: the balance says so.

    LIGGGHTS's set-up frame (frame 0) does not close: its wall records break Coulomb there
    (test_liggghts_setup_frame_wall_records_break_coulomb); the next frame closes to the
    O(dt) level of LAMMPS's.
    """
    rel = converted_frame(lig_file, 0)["relative"]
    assert rel[1] < 0.5
    # the force taken as on id2 instead (ids swapped), or wall components in the wrong order
    pairs = dict(lammps.PRESETS["liggghts"]["contact_columns"], id1="c_pgl[8]", id2="c_pgl[7]")
    wall = dict(PRESET_WALL_LIG, force=PRESET_WALL_LIG["force"][::-1])
    for name, kw in (("p", {"contact_columns": pairs}), ("w", {"wall_columns": wall})):
        other = _convert(
            LIG_ATOMS,
            tmp_path / f"{name}.h5",
            dt=5e-6,
            preset="liggghts",
            drum_radius=0.018,
            gravity=9.81,
            **kw,
            **LIG_FILES,
        )
        assert converted_frame(other, 0)["relative"][1] > 2.0, name
    with h5py.File(lig_file) as f:
        assert f["parameters"].attrs["source"] == "liggghts"
        assert f["particles/beads/position/step"][:].tolist() == [40000, 40200]


def test_liggghts_virial_and_open(lig_file):
    ds = assert_contact_virial(lig_file, frames=range(2))
    assert (ds["bead_count"].sum(("x", "z")) == 174).all()
    for t in range(2):
        assert converted_frame(lig_file, t)["bead_wall"]["bead"].size > 20


def test_drum_along_x_is_rotated_onto_y(tmp_path, si_file):
    """The si run relabelled so that its drum lies along x converts to the same file."""
    # new axes (X, Y, Z) = old (y, z, x): the drum axis (old y) becomes X
    rename = {"x": "z", "y": "x", "z": "y"}
    frames = []
    for text in _frames_text(SI_ATOMS):
        lines = text.splitlines(keepends=True)
        lines[4] = "ITEM: BOX BOUNDS pp ff ff\n"
        lines[5:8] = [lines[6], lines[7], lines[5]]
        cols = lines[8].split()
        for k, c in enumerate(cols):
            stem, axis = (
                (c[:-1], c[-1])
                if c[-1] in "xyz" and c[:-1] in ("", "v", "f", "omega")
                else (None, None)
            )
            if stem is not None:
                cols[k] = stem + rename[axis]
        lines[8] = " ".join(cols) + "\n"
        frames.append("".join(lines))
    atoms = _write(tmp_path / "atoms.x.dump", frames)

    def old_xyz(cols):  # the new frame's components, named by the old columns
        return (cols[1], cols[2], cols[0])

    cc = dict(
        CONTACTS,
        normal_force=old_xyz(CONTACTS["normal_force"]),
        tangential_force=old_xyz(CONTACTS["tangential_force"]),
    )
    wc = dict(WALL, force=old_xyz(WALL["force"]))
    out = _convert(
        atoms,
        tmp_path / "x.h5",
        contacts=SI_CONTACTS,
        dt=5e-6,
        contact_columns=cc,
        wall_columns=wc,
        drum_radius=0.018,
        gravity=(0.0, -9.81, 0.0),
        drum_axis="x",
    )
    with h5py.File(out) as f, h5py.File(si_file) as g:
        for name in (
            "particles/beads/position/value",
            "particles/beads/force/value",
            "particles/beads/angular_velocity/value",
            "contacts/bead_bead/branch",
            "contacts/bead_wall/force",
            "observables/force_balance_residual/value",
        ):
            np.testing.assert_array_equal(f[name][:], g[name][:], err_msg=name)
        assert f["parameters"].attrs["period"] == g["parameters"].attrs["period"]


def test_padded_columns_parse_the_same(tmp_path, si_file):
    """Rows written with a padded format (several spaces, as %20.15g gives) read the same."""
    frames = []
    for text in _frames_text(SI_ATOMS):
        lines = text.splitlines(keepends=True)
        rows = ["".join(f"{w:>22s}" for w in line.split()) + "\n" for line in lines[9:]]
        frames.append("".join(lines[:9] + rows))
    atoms = _write(tmp_path / "padded.dump", frames)
    out = _convert(atoms, tmp_path / "padded.h5", contacts=SI_CONTACTS, **SI)
    with h5py.File(out) as f, h5py.File(si_file) as g:
        for name in ("particles/beads/position/value", "particles/beads/force/value"):
            np.testing.assert_array_equal(f[name][:], g[name][:])


def test_malformed_middle_frame_is_an_error(tmp_path):
    frames = _frames_text(SI_ATOMS)
    lines = frames[1].splitlines(keepends=True)
    lines[12] = lines[12].replace(" ", " abc ", 1)
    frames[1] = "".join(lines)
    atoms = _write(tmp_path / "bad.dump", frames)
    with pytest.raises(
        DumpError,
        match=r"bad\.dump: frame 1 \(line 184\): its block holds "
        r"non-numeric text, expected 174 rows of 23 numbers",
    ):
        lammps.convert(atoms, tmp_path / "o.h5", **SI)


def test_liggghts_setup_frame_wall_records_break_coulomb(lig_file):
    """Why LIGGGHTS's set-up frame does not balance: its wall/gran/local records.

    On the set-up step most wall records carry a tangential force far beyond the Coulomb
    limit mu |Fn| (mu = 0.5 in tests/data/lammps/liggghts/in.drum), which the integrated
    per-atom forces do not contain: the residual sits on the beads touching the wall, and
    equals those records' tangential parts. On the next frame every record obeys Coulomb.
    """
    mu = 0.5
    ratios = []
    for t in range(2):
        fr = converted_frame(lig_file, t)
        bw = fr["bead_wall"]
        n_hat = bw["branch"] / np.linalg.norm(bw["branch"], axis=1)[:, None]
        fn = np.einsum("ij,ij->i", bw["force"], n_hat)
        ft = bw["force"] - fn[:, None] * n_hat
        ratio = np.linalg.norm(ft, axis=1) / (mu * np.abs(fn))
        ratios.append(ratio)
        if t == 0:
            residual = fr["force"] - _record_sum(fr)  # m g was subtracted on import
            off = np.linalg.norm(residual, axis=1) > 0.1 * _median_force(fr)
            assert set(np.flatnonzero(off)) <= set(bw["bead"].tolist())
            # putting back only the over-limit tangential parts removes most of the residual
            over = ratio > 1 + 1e-6
            fixed = residual.copy()
            np.add.at(fixed, bw["bead"][over], ft[over])
            assert np.abs(fixed).max() < 0.25 * np.abs(residual).max()
    assert np.mean(ratios[0] > 2) > 0.8 and ratios[0].max() > 100
    assert ratios[1].max() < 1 + 1e-6
