"""granflow.h5md: what the writer writes is the declared layout, and the reader reads it back."""

from __future__ import annotations

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

from granflow.errors import MissingDataError, TrajectoryFormatError
from granflow.h5md import (
    H5MDSource,
    TrajectoryWriter,
    has_checkpoint,
    is_h5md,
    layout,
    n_frames,
    read_checkpoint,
    read_observables,
    read_parameters,
)

N = 5
PAIRS = [np.array([[0, 1], [1, 2], [3, 4]]), np.empty((0, 2), int), np.array([[2, 4]])]
WALL = [np.array([0, 4]), np.array([3]), np.empty(0, int)]


def _frame(k: int) -> dict:
    rng = np.random.default_rng(k)
    x = rng.normal(size=(N, 3))
    pairs, wall = PAIRS[k], WALL[k]
    return dict(
        position=x,
        velocity=rng.normal(size=(N, 3)),
        force=rng.normal(size=(N, 3)),
        angular_velocity=rng.normal(size=(N, 3)),
        pairs=pairs,
        pair_force=rng.normal(size=(len(pairs), 3)),
        pair_branch=rng.normal(size=(len(pairs), 3)),
        wall_bead=wall,
        wall_id=np.arange(len(wall)) - 1,
        wall_force=rng.normal(size=(len(wall), 3)),
        wall_branch=rng.normal(size=(len(wall), 3)),
        observables=dict(
            kinetic_energy=0.5 * k,
            contact_count=len(pairs),
            wall_contact_count=len(wall),
            head=float(x[:, 2].max()),
            shoulder=np.nan,
            centre_of_mass=x.mean(axis=0),
            drum_torque=2.0 * k,
        ),
    )


@pytest.fixture
def run(tmp_path):
    path = tmp_path / "run.h5"
    with TrajectoryWriter(
        path,
        radius=np.full(N, 1e-3),
        mass=np.full(N, 2e-5),
        species=[0, 1, 0, 1, 0],
        scene_json=json.dumps({"kind": "test"}),
        parameters={"dt": 1e-6, "drum_rpm": 35.0},
        period=0.01,
        box_edges=[0.1, 0.01, 0.1],
        angular_velocity=True,
        observable_units={"drum_torque": "N m"},
    ) as w:
        for k in range(len(PAIRS)):
            w.append(10 * k, 1e-5 * k, **_frame(k))
            w.write_checkpoint({"step": 10 * k, "x": _frame(k)["position"], "k": k})
    return path


def _datasets(group: h5py.Group) -> dict[str, h5py.Dataset]:
    """Every dataset by every hard-linked path (h5py's visititems sees a shared one once)."""
    found = {}
    for name in group:
        if isinstance(group.get(name, getlink=True), h5py.SoftLink):
            continue  # the checkpoint link names a slot that is walked anyway
        obj = group[name]
        if isinstance(obj, h5py.Dataset):
            found[group.name.rstrip("/") + "/" + name] = obj
        else:
            found.update(_datasets(obj))
    return found


def test_every_dataset_written_is_declared_in_layout_with_its_unit(run):
    """The writer's file holds exactly the datasets layout.py names, with layout.py's units."""
    expected: dict[str, str | None] = {}
    for name, element in layout.ELEMENTS.items():
        group = layout.element_path(name)
        expected.update(
            {
                f"{group}/step": layout.STEP_UNIT,
                f"{group}/time": layout.TIME_UNIT,
                f"{group}/value": element.unit,
            }
        )
    expected.update(
        {
            f"{layout.BOX_EDGES}/step": layout.STEP_UNIT,
            f"{layout.BOX_EDGES}/time": layout.TIME_UNIT,
            f"{layout.BOX_EDGES}/value": layout.ELEMENTS["position"].unit,
        }
    )
    for name, (unit, _) in layout.CONSTANTS.items():
        expected[layout.element_path(name)] = unit
    for kind, records in layout.CONTACT_SCHEMA.items():
        group = layout.contact_path(kind)
        expected.update({f"{group}/step": layout.STEP_UNIT, f"{group}/time": layout.TIME_UNIT})
        expected.update({f"{group}/{name}": "1" for name in layout.CONTACT_INDEX})
        expected.update({f"{group}/{rec.name}": rec.unit for rec in records})
    units = {**layout.OBSERVABLE_UNITS, "drum_torque": "N m"}
    for name, unit in units.items():
        group = layout.observable_path(name)
        expected.update(
            {
                f"{group}/step": layout.STEP_UNIT,
                f"{group}/time": layout.TIME_UNIT,
                f"{group}/value": unit,
            }
        )
    expected[layout.SCENE] = None
    with h5py.File(run) as f:
        written = _datasets(f)
        checkpoint = {p for p in written if p.startswith(layout.CHECKPOINT_ROOT + "/")}
        assert set(written) - checkpoint == set(expected)
        for path, unit in expected.items():
            if unit is not None:
                assert f[path].attrs["unit"] == unit, path
        assert all(p.startswith(layout.CHECKPOINT_SLOTS) for p in checkpoint)
        # one commit point: every step/time is the position's, hard-linked
        for path in expected:
            if path.endswith(("/step", "/time")):
                leaf = layout.STEP if path.endswith("/step") else layout.TIME
                assert f[path].id == f[leaf].id, path
        assert tuple(f[layout.H5MD].attrs["version"]) == layout.H5MD_VERSION
        assert tuple(f[layout.GRANFLOW_MODULE].attrs["version"]) == layout.GRANFLOW_MODULE_VERSION
        assert tuple(f[layout.UNITS_MODULE].attrs["version"]) == layout.UNITS_MODULE_VERSION


def test_source_reads_back_frames_and_ragged_contacts_exactly(run):
    with H5MDSource(run) as src:
        assert src.is_granflow and src.n_frames == len(PAIRS) and src.n_atoms == N
        np.testing.assert_array_equal(src.step, [0, 10, 20])
        assert src.scene_json == json.dumps({"kind": "test"})
        np.testing.assert_array_equal(src.species, [0, 1, 0, 1, 0])
        for k in range(src.n_frames):
            ref = _frame(k)
            data = src.read_frame(k, elements=tuple(layout.ELEMENTS))
            for name in layout.ELEMENTS:
                np.testing.assert_array_equal(data[name], ref[name])  # float64, no rounding
            c = src.read_contacts(k)
            assert (c.frame, c.step, c.n_pairs, c.n_wall) == (
                k,
                10 * k,
                len(PAIRS[k]),
                len(WALL[k]),
            )
            np.testing.assert_array_equal(c.pairs, ref["pairs"])
            np.testing.assert_array_equal(c.force, ref["pair_force"])
            np.testing.assert_array_equal(c.branch, ref["pair_branch"])
            np.testing.assert_array_equal(c.wall_bead, ref["wall_bead"])
            np.testing.assert_array_equal(c.wall, ref["wall_id"])
            np.testing.assert_array_equal(c.wall_force, ref["wall_force"])
            np.testing.assert_array_equal(c.wall_branch, ref["wall_branch"])
            np.testing.assert_array_equal(src.box(k), [0.1, 0.01, 0.1])


def test_a_partial_trailing_frame_is_not_read(run):
    """A killed run extends the series before step/time: readers see the committed frames."""
    with h5py.File(run, "r+") as f:
        for name in ("position", "velocity", "force", "angular_velocity"):
            ds = f[f"{layout.element_path(name)}/value"]
            ds.resize(ds.shape[0] + 1, axis=0)
        for name in layout.OBSERVABLE_UNITS:
            ds = f[f"{layout.observable_path(name)}/value"]
            ds.resize(ds.shape[0] + 1, axis=0)
        grp = f[layout.contact_path("bead_bead")]
        for name in layout.CONTACT_INDEX:
            grp[name].resize(grp[name].shape[0] + 1, axis=0)
    with H5MDSource(run) as src:
        assert src.n_frames == len(PAIRS)
    assert n_frames(run) == len(PAIRS)
    assert all(len(v) == len(PAIRS) for v in read_observables(run).values.values())


def test_observables_parameters_and_checkpoint(run):
    obs = read_observables(run)
    assert obs.units == {**layout.OBSERVABLE_UNITS, "drum_torque": "N m"}
    np.testing.assert_array_equal(obs.time, [0.0, 1e-5, 2e-5])
    np.testing.assert_array_equal(obs.step, [0, 10, 20])
    np.testing.assert_array_equal(obs.values["kinetic_energy"], [0.0, 0.5, 1.0])
    assert obs.values["centre_of_mass"].shape == (3, 3)
    params = read_parameters(run)
    assert params["dt"] == 1e-6 and params["drum_rpm"] == 35.0 and params["period"] == 0.01
    assert has_checkpoint(run)
    state = read_checkpoint(run)
    assert state["step"] == 20 and state["k"] == 2
    np.testing.assert_array_equal(state["x"], _frame(2)["position"])
    assert is_h5md(run)


def test_foreign_and_missing_files(tmp_path):
    plain = tmp_path / "plain.h5"
    with h5py.File(plain, "w") as f:
        f.create_group("parameters").attrs["dt"] = 2.0
    assert read_parameters(plain) == {"dt": 2.0}
    assert not is_h5md(plain) and not has_checkpoint(plain)
    with pytest.raises(MissingDataError, match="no /observables group"):
        read_observables(plain)
    with pytest.raises(TrajectoryFormatError, match="not a granflow trajectory"):
        read_parameters(plain, granflow_only=True)
    with pytest.raises(TrajectoryFormatError, match="not a granflow trajectory"):
        n_frames(plain)
    assert not is_h5md(tmp_path / "missing.h5")


def test_the_format_layer_imports_nothing_above_it():
    """granflow.h5md is the bottom layer: importing it loads only granflow.errors besides."""
    code = (
        "import sys, granflow.h5md; "
        "print(' '.join(sorted(m for m in sys.modules if m.startswith('granflow'))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    others = [
        m
        for m in out
        if m not in ("granflow", "granflow.errors") and not m.startswith("granflow.h5md")
    ]
    assert others == [], others
