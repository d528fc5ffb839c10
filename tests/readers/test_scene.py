"""Small Dataset attributes (issue 15 item 10) and :func:`granflow.readers.scene`.

A Dataset carries the scene parameters, not the scene: the scene JSON (every bead's
state) stays in the file, and ``granflow.readers.scene`` reads it back exactly.
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
import xarray as xr

import granflow
import granflow.fields
import granflow.h5md
import granflow.readers as gr
from granflow.errors import MissingDataError, SceneError

from .synthetic import drum_parameters, random_beads, write_trajectory

#: "small": the attributes of a run's Dataset as text, far under one bead array's
MAX_ATTRS_TEXT = 4096


def _tiny(rpm):
    return granflow.Scene.drum(rpm=rpm, drum_diameter=0.03, drum_length=0.012, fill=0.3)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two real (tiny) engine runs at 35 and 20 rpm: ~3 s warm."""
    out = tmp_path_factory.mktemp("scene")
    made = {}
    for rpm, duration in ((35, 0.004), (20, 0.001)):
        scene = _tiny(rpm)
        path = out / f"rpm{rpm}.h5"
        granflow.simulate(scene, path, duration=duration, snapshot_every=500, progress=False)
        made[rpm] = (scene, path)
    return made


def _attrs_text(attrs) -> int:
    return sum(len(str(k)) + len(str(v)) for k, v in attrs.items())


def _check_small(attrs, n_beads):
    assert "scene" not in attrs
    assert _attrs_text(attrs) < MAX_ATTRS_TEXT, {k: len(str(v)) for k, v in attrs.items()}
    sizes = {k: np.size(v) for k, v in attrs.items()}
    assert max(sizes.values()) < n_beads, sizes  # no per-bead array


def test_attrs_are_small_and_the_scene_round_trips(runs):
    scene, path = runs[35]
    stored = granflow.h5md.read_scene(path)
    assert stored == scene.to_json()
    assert len(stored) > 3 * MAX_ATTRS_TEXT  # what every Dataset used to carry (110 beads)
    ds = granflow.open(path)
    _check_small(ds.attrs, scene.n_beads)
    # the scene parameters stay (docs/dataset.rst)
    for key in (
        "bead_diameter",
        "particle_density",
        "period",
        "drum_radius",
        "drum_rpm",
        "gravity",
        "dt",
    ):
        assert key in ds.attrs, key
    assert ds.attrs["drum_rpm"] == 35 and ds.attrs["n_beads"] == scene.n_beads
    # the full scene is one call away, from the path or from the Dataset
    assert gr.scene(path).to_json() == scene.to_json()
    assert gr.scene(str(path)).to_json() == scene.to_json()
    assert gr.scene(ds).to_json() == scene.to_json()
    # pooled and selected Datasets keep the small attributes and still find the scene
    pooled = granflow.fields.pool(ds, time=ds.sizes["time"])
    _check_small(pooled.attrs, scene.n_beads)
    assert gr.scene(pooled).to_json() == scene.to_json()
    assert gr.scene(ds.isel(time=slice(1, 3))).n_beads == scene.n_beads


def test_scene_of_a_sweep_dataset(runs):
    ds = granflow.open_sweep([runs[35][1], runs[20][1]])
    _check_small(ds.attrs, runs[20][0].n_beads)
    with pytest.raises(
        ValueError,
        match=r"stacks 2 runs \(rpm \[20.0, 35.0\]\); say which "
        r"with rpm=, e.g. scene\(ds, rpm=20\)",
    ):
        gr.scene(ds)
    for rpm, (scene, _) in runs.items():
        assert gr.scene(ds, rpm=rpm).to_json() == scene.to_json()
        assert gr.scene(ds.sel(rpm=rpm)).to_json() == scene.to_json()
    with pytest.raises(
        ValueError,
        match=r"no run at 50 rpm in the Dataset's runs; their "
        r"speeds are \[20.0, 35.0\] rpm",
    ):
        gr.scene(ds, rpm=50)


def _synthetic(path, **kw):
    rng = np.random.default_rng(0)
    pos, radius, mass = random_beads(rng, 40)
    write_trajectory(path, pos[None], np.zeros_like(pos)[None], radius, mass, **kw)
    return path


def test_scene_refuses_what_is_not_a_granflow_scene(tmp_path):
    # the synthetic writer stores {"synthetic": true}: JSON, but no scene
    path = _synthetic(tmp_path / "synthetic.h5", parameters=drum_parameters())
    with pytest.raises(SceneError, match="synthetic.h5 /parameters/scene: no 'positions'"):
        gr.scene(path)
    with h5py.File(path, "r+") as f:
        del f["parameters/scene"]
        f["parameters"].create_dataset(
            "scene", data=json.dumps({"importer": "granflow.readers.lammps"})
        )
    with pytest.raises(
        SceneError,
        match=r"imported by granflow.readers.lammps, not simulated "
        r"by granflow; /parameters/scene holds the import",
    ):
        gr.scene(path)
    with h5py.File(path, "r+") as f:
        del f["parameters/scene"]
    assert granflow.h5md.read_scene(path) is None
    with pytest.raises(
        MissingDataError,
        match="no /parameters/scene; only runs simulated by granflow store their scene",
    ):
        gr.scene(path)
    with pytest.raises(ValueError, match=r"names no run file .*; pass the run file's path"):
        gr.scene(xr.Dataset())
    with pytest.raises(TypeError, match="takes a run file's path or a granflow Dataset; got int"):
        gr.scene(3)


def test_per_bead_parameters_stay_out_of_the_attrs(tmp_path):
    """A writer may put a bead array in /parameters; the Dataset says so and leaves it out."""
    radii = np.full(40, 1e-3)
    path = _synthetic(tmp_path / "beads.h5", parameters=drum_parameters(radii=radii))
    ds = granflow.open(path)
    assert "radii" not in ds.attrs and "drum_radius" in ds.attrs
    assert (
        "/parameters radii (40 values): arrays of over 16 values, not copied to the "
        "attributes; read them with granflow.h5md.read_parameters(path)"
    ) in ds.attrs["notes"]
    np.testing.assert_array_equal(granflow.h5md.read_parameters(path)["radii"], radii)
