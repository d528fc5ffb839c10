"""The YADE route on frames YADE itself exported (tests/data/yade: 300 beads, 3 frames).

tests/data/yade/drum.py is the YADE script (a facet drum turning at 35 rpm, the exporter
between InteractionLoop and NewtonIntegrator); tests/data/yade/frames is its output.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import warnings

import h5py
import numpy as np
import pytest

import granflow
from granflow.errors import MissingDataError, TrajectoryError
from granflow.readers import yade
from granflow.readers.lammps import ForceBalanceWarning
from granflow.readers.yade import YadeError

from .converted import assert_contact_virial, converted_frame

DATA = os.path.join(os.path.dirname(__file__), "..", "data", "yade")
FRAMES = os.path.join(DATA, "frames")
R = 0.03
ROUND_OFF = 1e-12  # relative to the median contact force; float64 frames


@pytest.fixture(scope="module")
def yade_file(tmp_path_factory):
    return yade.convert(FRAMES, tmp_path_factory.mktemp("yade") / "yade.h5", drum_radius=R)


def _record_sum(fr):
    total = np.zeros_like(fr["force"])
    bb, bw = fr["bead_bead"], fr["bead_wall"]
    np.add.at(total, bb["pairs"][:, 0], bb["force"])
    np.add.at(total, bb["pairs"][:, 1], -bb["force"])
    np.add.at(total, bw["bead"], bw["force"])
    return total


def _median_force(fr):
    return np.median(
        np.linalg.norm(np.concatenate([fr["bead_bead"]["force"], fr["bead_wall"]["force"]]), axis=1)
    )


@pytest.mark.parametrize("t", [0, 1, 2])
def test_every_frame_balances_to_round_off(yade_file, t):
    """O.forces.f = sum of the interaction records, bead by bead (one state, one evaluation)."""
    fr = converted_frame(yade_file, t)
    assert fr["bead_bead"]["pairs"].shape[0] > 100 and fr["bead_wall"]["bead"].size > 20
    residual = np.abs(fr["force"] - _record_sum(fr)).max()
    assert residual < ROUND_OFF * _median_force(fr)
    assert fr["relative"][t] < ROUND_OFF
    # not trivially: the beads carry forces of the size of the contacts
    assert np.abs(fr["force"]).max() > _median_force(fr)


def test_records_follow_the_layout(yade_file):
    fr = converted_frame(yade_file, 0)
    pairs, force, branch = (fr["bead_bead"][k] for k in ("pairs", "force", "branch"))
    r = fr["radius"]
    assert np.all(pairs[:, 0] < pairs[:, 1])
    # the force on alpha repels it from beta (normal part), branch = x_alpha - x_beta
    assert np.mean(np.einsum("ij,ij->i", force, branch) > 0) > 0.95
    np.testing.assert_allclose(branch, fr["position"][pairs[:, 0]] - fr["position"][pairs[:, 1]])
    assert np.all(np.linalg.norm(branch, axis=1) <= r[pairs[:, 0]] + r[pairs[:, 1]])
    # walls: the contact point lies within a radius of the bead, the force pushes it inward
    bw = fr["bead_wall"]
    assert np.all(np.linalg.norm(bw["branch"], axis=1) <= r[bw["bead"]] * (1 + 1e-9))
    assert np.mean(np.einsum("ij,ij->i", bw["force"], bw["branch"]) > 0) > 0.95
    assert set(np.unique(bw["wall"])) == {-1}  # the facets are the exporter's drum


def test_total_contact_virial(yade_file):
    """sum over bins of sigma_c V = -sum of f (x) b over pair and wall records, each frame."""
    ds = assert_contact_virial(yade_file)
    assert ds.attrs["wall_contacts_in_stress"] == 1


def test_open_gives_the_beads_and_the_scene(yade_file):
    ds = granflow.open(yade_file)
    with open(os.path.join(FRAMES, "meta.json")) as f:
        meta = json.load(f)
    assert ds.sizes["time"] == 3
    np.testing.assert_array_equal(np.diff(ds.step.values), [200, 200])
    np.testing.assert_allclose(np.diff(ds.time.values), 200 * ds.attrs["dt"], rtol=1e-9)
    assert (ds["bead_count"].sum(("x", "z")) == 300).all()
    with h5py.File(yade_file) as f:
        mass = f["particles/beads/mass"][:].sum()
    np.testing.assert_allclose((ds.density * ds.bin_volume).sum(("x", "z")), mass, rtol=1e-12)
    assert ds.attrs["bead_diameter"] == pytest.approx(0.003, rel=0.1)
    assert ds.attrs["particle_density"] == pytest.approx(2500.0, rel=1e-12)
    np.testing.assert_allclose(ds.attrs["gravity"], meta["gravity"])
    assert ds.attrs["drum_radius"] == R
    with h5py.File(yade_file) as f:
        assert f["parameters"].attrs["source"] == "yade"
        assert f["parameters"].attrs["yade_version"] == "2023.02a"
    assert "force balance" in ds.attrs["import_notes"]
    # a drum at 35 rpm: the bed's centre turns with the drum, the flowing layer opposite
    assert 0.3 < float(ds.packing_fraction.max()) < 0.74


# ------------------------------------------------------------------ bad input
def _copy(tmp_path, name="frames"):
    dst = tmp_path / name
    shutil.copytree(FRAMES, dst)
    return dst


def _edit(path, **changes):
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    for k, fn in changes.items():
        data[k] = fn(data[k])
    np.savez(path, **data)


def test_wrong_force_convention_warns(tmp_path):
    """Forgetting the shear force breaks the balance by O(1)."""
    frames = _copy(tmp_path)
    for p in sorted(frames.glob("frame_*.npz")):
        _edit(p, shear_force=np.zeros_like)
    with pytest.warns(
        ForceBalanceWarning,
        match=r"frames: the per-bead force balance is off "
        r"by more than 1e-06 .* in 3 of 3 frame\(s\).*-\(normalForce \+ shearForce\)",
    ):
        yade.convert(frames, tmp_path / "o.h5")


def test_not_an_exporter_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(
        MissingDataError,
        match=r"empty: no meta\.json; this is not a folder "
        r"written by granflow's YADE exporter.*yade_export\.py",
    ):
        yade.convert(tmp_path / "empty", tmp_path / "o.h5")
    assert not (tmp_path / "o.h5").exists()


def test_spheres_changing_are_refused_and_nothing_is_written(tmp_path):
    frames = _copy(tmp_path)
    second = sorted(frames.glob("frame_*.npz"))[1]
    _edit(second, ids=lambda a: np.where(a == a.max(), a.max() + 1000, a))
    out = tmp_path / "o.h5"
    with pytest.raises(
        YadeError,
        match=r"frame_0000033200\.npz: step 33200: the spheres differ "
        r"from the first frame's \(1 missing.*1 new",
    ):
        yade.convert(frames, out)
    assert not out.exists() and not list(tmp_path.glob("*.partial"))


def test_steps_going_backwards(tmp_path):
    frames = _copy(tmp_path)
    last = sorted(frames.glob("frame_*.npz"))[-1]
    _edit(last, step=lambda s: np.int64(100))
    with pytest.raises(YadeError, match=r"step 100 does not follow the previous frame's 33200"):
        yade.convert(frames, tmp_path / "o.h5")


def test_cut_off_last_frame_is_dropped(tmp_path):
    frames = _copy(tmp_path)
    last = sorted(frames.glob("frame_*.npz"))[-1]
    last.write_bytes(last.read_bytes()[:1000])
    out = yade.convert(frames, tmp_path / "o.h5")
    with h5py.File(out) as f:
        assert f["particles/beads/position/step"][:].tolist() == [33000, 33200]
        assert "cut off (a killed run); dropped" in f["parameters"].attrs["import_notes"]


def test_errors_are_trajectory_errors():
    assert issubclass(YadeError, TrajectoryError)


def test_cli_convert_yade(tmp_path, yade_file):
    from granflow.cli import main

    out = tmp_path / "cli.h5"
    assert main(["convert", "yade", FRAMES, "--drum-radius", str(R), "-q", "-o", str(out)]) == 0
    with h5py.File(out) as f, h5py.File(yade_file) as g:
        for name in (
            "particles/beads/force/value",
            "contacts/bead_bead/force",
            "contacts/bead_wall/branch",
        ):
            np.testing.assert_array_equal(f[name][:], g[name][:])


def test_exporter_path_is_the_standalone_file():
    import ast

    with open(yade.EXPORTER) as f:
        tree = ast.parse(f.read())
    assert any(isinstance(n, ast.ClassDef) and n.name == "GranflowExporter" for n in tree.body)
    # it must run in YADE's Python, which has numpy but neither granflow nor h5py
    imported = {
        a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names
    }
    imported |= {
        n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module
    }
    assert imported <= {"__future__", "json", "os", "numpy", "yade"}, imported


# ------------------------------------------------------------------ YADE itself
@pytest.mark.slow
@pytest.mark.skipif(shutil.which("yade") is None, reason="YADE (Debian package yade) not installed")
def test_yade_rerun_balances(tmp_path):
    out_dir = tmp_path / "frames"
    subprocess.run(
        ["yade", "-j1", "-n", "-x", os.path.join(DATA, "drum.py"), str(out_dir)],
        check=True,
        capture_output=True,
        cwd=tmp_path,
        timeout=600,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error", ForceBalanceWarning)
        out = yade.convert(out_dir, tmp_path / "y.h5", drum_radius=R)
    for t in range(3):
        fr = converted_frame(out, t)
        assert np.abs(fr["force"] - _record_sum(fr)).max() < ROUND_OFF * _median_force(fr)
