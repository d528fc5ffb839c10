"""granflow study physics: each physics option on a tiny drum, its Dataset, its truths.

The five models of :data:`granflow.study.MODELS` run on the D/d = 15 drum of ~200 beads of
``test_accuracy`` for 0.08 s, two seeds each, on an in-process dask cluster. Besides the
bookkeeping (dims, units, reasons, resume), two physical truths are checked: a scene
without friction integrates and writes no rotations, and a drum wall without friction
cannot turn the bed (a smooth circular wall pushes along the radius only).
"""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np
import pytest
import xarray as xr

import granflow as gf
from granflow.dem import GLASS, STEEL
from granflow.h5md import H5MDSource
from granflow.study import (
    MODELS,
    OUTCOMES,
    PHYSICS_OUTCOMES,
    PHYSICS_RESULTS,
    StudyError,
    format_physics_table,
    model_options,
    physics,
    physics_error,
    plan_physics,
)

TINY = dict(
    tc=4e-4,
    dt_ratio=20,
    seeds=[0, 1],
    diameter_ratio=15,
    settle=0.02,
    duration=0.06,
    frame_interval=0.005,
    progress=False,
)
PLAN = {k: v for k, v in TINY.items() if k != "progress"}


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0"
    ) as c:
        yield c.scheduler_address


@pytest.fixture(scope="module")
def study(tmp_path_factory, cluster):
    out = tmp_path_factory.mktemp("phys")
    ds = physics(out, scheduler=cluster, **TINY)
    return out, ds


def _path(out, model, seed):
    return next(r.path for r in plan_physics(out, **PLAN) if r.model == model and r.seed == seed)


def test_the_models_change_only_their_option():
    glass, steel = (dataclasses.replace(m, contact_duration=4e-4) for m in (GLASS, STEEL))
    ref = model_options("reference", glass, steel)
    assert ref == {"material": glass, "drum_material": steel, "no_tension": False}
    assert model_options("no_tension", glass, steel)["no_tension"] is True
    free = model_options("frictionless", glass, steel)
    assert free["material"].friction == 0 and free["drum_material"].friction == 0
    assert free["material"].restitution_normal == glass.restitution_normal
    beads = model_options("frictionless_beads", glass, steel)
    assert beads["material"].friction == 0 and beads["drum_material"] == steel
    wall = model_options("frictionless_wall", glass, steel)
    assert wall["material"] == glass and wall["drum_material"].friction == 0
    scene = {
        m: gf.Scene.drum(drum_diameter=0.045, drum_length=0.0072, **model_options(m, glass, steel))
        for m in MODELS
    }
    # only the scene with no friction anywhere drops the rotations
    assert [m for m in MODELS if not scene[m].has_friction] == ["frictionless"]
    with pytest.raises(KeyError, match="is not one of"):
        model_options("hertz", glass, steel)


def test_dataset_has_the_dims_coords_and_units(study):
    out, ds = study
    assert dict(ds.sizes) == {"model": len(MODELS), "seed": 2}
    assert ds["model"].values.tolist() == list(MODELS)
    assert float(ds["tc"]) == 4e-4 and ds["tc"].attrs["units"] == "s"
    assert float(ds["diameter_ratio"]) == 15
    for name, (units, _) in {**OUTCOMES, **PHYSICS_OUTCOMES}.items():
        assert ds[name].dims == ("model", "seed")
        assert ds[name].attrs["units"] == units
    assert ds["done"].all()
    assert np.isfinite(ds["cpu_per_second"]).all() and bool((ds["cpu_per_second"] > 0).all())
    assert (ds["coordination"] > 1).all()
    stored = xr.open_dataset(pathlib.Path(out) / PHYSICS_RESULTS)
    assert stored["bed_rotation"].attrs["units"] == "1"
    np.testing.assert_array_equal(stored["bed_rotation"].values, ds["bed_rotation"].values)


def test_a_frictionless_scene_writes_no_rotations(study):
    out, ds = study
    with H5MDSource(_path(out, "frictionless", 0)) as src:
        assert "angular_velocity" not in src.elements
    with H5MDSource(_path(out, "frictionless_beads", 0)) as src:
        assert "angular_velocity" in src.elements
    spin = ds["mean_spin"]
    assert spin.sel(model="frictionless").isnull().all()
    why = str(ds["reason_mean_spin"].sel(model="frictionless", seed=0).values)
    assert "no angular_velocity in the run file" in why
    others = spin.sel(model=[m for m in MODELS if m != "frictionless"])
    assert bool((others > 0).all())
    # without bead-bead friction only the beads on the wall are spun (by the wall's friction)
    assert bool((spin.sel(model="frictionless_beads") < spin.sel(model="reference")).all())


def test_a_drum_wall_without_friction_does_not_turn_the_bed(study):
    _, ds = study
    rot = ds["bed_rotation"]
    # the frictional wall drags the bed round with it (positive rpm: positive about +y)
    ref = rot.sel(model="reference")
    assert bool((ref > 0.3).all()) and bool((ref < 1.0).all())
    for m in ("frictionless_wall", "frictionless"):
        assert bool((np.abs(rot.sel(model=m)) < 0.5 * ref.min()).all())


def test_the_comparison_is_against_the_reference(study):
    _, ds = study
    err = physics_error(ds)
    assert float(err["error"].sel(outcome="coordination", model="reference")) == 0.0
    assert float(err["speedup"].sel(model="reference")) == pytest.approx(1.0)
    assert bool((err["cost_low"] <= err["cost"]).all() and (err["cost"] <= err["cost_high"]).all())
    # the noise of a comparison pools the two models' seed spreads
    x = ds["coordination"].sel(model=["reference", "no_tension"])
    dev2 = ((x - x.mean("seed")) ** 2).sum().item()
    sigma = float(err["noise"].sel(outcome="coordination", model="no_tension"))
    assert sigma == pytest.approx(np.sqrt(dev2 / 2))
    z = float(err["error_noise"].sel(outcome="coordination", model="no_tension"))
    assert z == pytest.approx(
        float(err["error"].sel(outcome="coordination", model="no_tension")) / sigma
    )
    text = format_physics_table(ds)
    for m in MODELS:
        assert f"| {m} " in text
    assert "σ (reference)" in text and "1.00×" in text


def test_resume_reuses_finished_runs(study, cluster, monkeypatch):
    out, first = study
    calls = []
    monkeypatch.setattr(gf, "simulate", lambda *a, **k: calls.append(a))
    again = physics(out, scheduler=cluster, **TINY)
    assert calls == []
    xr.testing.assert_identical(again[list(PHYSICS_OUTCOMES)], first[list(PHYSICS_OUTCOMES)])
    # without the store, the complete run files are analysed, not simulated
    (pathlib.Path(out) / PHYSICS_RESULTS).unlink()
    third = physics(out, scheduler=cluster, **{**TINY, "models": ["reference", "no_tension"]})
    assert calls == []
    np.testing.assert_array_equal(
        third["bed_rotation"].values,
        first["bed_rotation"].sel(model=["reference", "no_tension"]).values,
    )


def test_parameters_are_checked(study, cluster):
    with pytest.raises(StudyError, match="'reference' is needed"):
        plan_physics("x", models=["no_tension"])
    with pytest.raises(StudyError, match=r"\['hertz'\] are not among"):
        plan_physics("x", models=["reference", "hertz"])
    with pytest.raises(StudyError, match="at least 2 are needed"):
        plan_physics("x", seeds=[0])
    out, _ = study
    with pytest.raises(StudyError, match="tc: 0.0004 there, 0.0008 now"):
        physics(out, scheduler=cluster, **{**TINY, "tc": 8e-4})


def test_cli_runs_the_study(study, cluster, capsys):
    from granflow.cli import main

    out, _ = study
    argv = ["study", "physics", "-o", str(out), "--models", "reference,no_tension", "--tc", "4e-4"]
    argv += ["--seeds", "0,1", "--diameter-ratio", "15", "--settle", "0.02", "--duration", "0.06"]
    argv += ["--frame-interval", "0.005", "--scheduler", cluster]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "4 runs, 4 already in" in text and "| no_tension " in text
    assert main(["study", "physics", "-o", str(out), "--models", "no_tension"]) == 1
    assert "'reference' is needed" in capsys.readouterr().out
