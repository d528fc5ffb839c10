"""granflow study accuracy: the matrix on a tiny drum, its Dataset, resume, failures.

The study runs on an in-process dask cluster (threads, so that a counting wrapper around
``granflow.simulate`` sees every call) on a D/d = 15 drum of ~200 beads for 0.08 s: the
outcomes are not physics here, only their bookkeeping is tested.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest
import xarray as xr

import granflow as gf
from granflow.study import OUTCOMES, RESULTS, StudyError, accuracy, analyse_run, plan_accuracy

TINY = dict(
    tc=[4e-4, 8e-4],
    dt_ratio=[20],
    seeds=[0, 1],
    diameter_ratio=[15],
    settle=0.02,
    duration=0.06,
    frame_interval=0.005,
    progress=False,
)


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0"
    ) as c:
        yield c.scheduler_address


@pytest.fixture
def counted(monkeypatch):
    """Count granflow.simulate calls (the study's workers are threads of this process)."""
    calls = []
    real = gf.simulate

    def simulate(*args, **kwargs):
        calls.append(str(args[1]) if not kwargs.get("resume") else ("resume", str(args[1])))
        return real(*args, **kwargs)

    monkeypatch.setattr(gf, "simulate", simulate)
    return calls


@pytest.fixture(scope="module")
def study(tmp_path_factory, cluster):
    out = tmp_path_factory.mktemp("acc")
    ds = accuracy(out, scheduler=cluster, **TINY)
    return out, ds


def test_dataset_has_the_dims_coords_and_units(study):
    out, ds = study
    assert dict(ds.sizes) == {"tc": 2, "dt_ratio": 1, "seed": 2, "diameter_ratio": 1}
    np.testing.assert_allclose(ds["tc"], [4e-4, 8e-4])
    assert ds["tc"].attrs["units"] == "s"
    assert ds["diameter_ratio"].values.tolist() == [15.0]
    for name, (units, _) in OUTCOMES.items():
        assert ds[name].dims == ("tc", "dt_ratio", "seed", "diameter_ratio")
        assert ds[name].attrs["units"] == units
    for p in ("mu1", "mu2", "I0", "phi_max"):
        assert ds[p + "_low"].attrs["units"] == "1"
    assert ds["done"].all()
    # the cost is measured on every run (how it scales is a benchmark's question, not a test's)
    cost = ds["cpu_per_second"].mean("seed").squeeze()
    assert np.isfinite(cost).all() and bool((cost > 0).all())
    # contacts exist in a settled bed: coordination and overlap are measured
    assert (ds["coordination"] > 1).all() and (ds["overlap_max"] > 0).all()
    stored = xr.open_dataset(out / RESULTS)
    assert stored["repose_ellipse"].attrs["units"] == "degree"
    np.testing.assert_array_equal(stored["coordination"].values, ds["coordination"].values)


def test_resume_reuses_finished_runs_and_outcomes(study, cluster, counted):
    out, first = study
    h5 = sorted(pathlib.Path(out).rglob("*.h5"))
    assert len(h5) == 4
    mtimes = [p.stat().st_mtime_ns for p in h5]
    again = accuracy(out, scheduler=cluster, **TINY)
    assert counted == []
    xr.testing.assert_identical(again[list(OUTCOMES)], first[list(OUTCOMES)])
    # without the results store, the complete run files are analysed, not simulated
    (pathlib.Path(out) / RESULTS).unlink()
    third = accuracy(out, scheduler=cluster, **TINY)
    assert counted == []
    assert [p.stat().st_mtime_ns for p in h5] == mtimes
    np.testing.assert_array_equal(third["repose_ellipse"].values, first["repose_ellipse"].values)
    np.testing.assert_array_equal(third["cpu_per_second"].values, first["cpu_per_second"].values)


def test_a_missing_run_is_simulated_and_only_that_one(study, cluster, counted, tmp_path):
    out, first = study
    # a fresh folder with one seed's file copied over: only the other seed is simulated
    runs = plan_accuracy(tmp_path, **{k: v for k, v in TINY.items() if k != "progress"})
    src = plan_accuracy(out, **{k: v for k, v in TINY.items() if k != "progress"})
    for a, b in zip(src[:1], runs[:1]):
        pathlib.Path(b.path).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(b.path).write_bytes(pathlib.Path(a.path).read_bytes())
    accuracy(tmp_path, scheduler=cluster, **TINY)
    assert sorted(map(str, counted)) == sorted(r.path for r in runs[1:])


def test_a_failed_simulation_is_nan_with_its_reason(tmp_path, cluster):
    # dt = tc is far above the stability limit: the engine refuses it
    ds = accuracy(tmp_path, scheduler=cluster, **{**TINY, "tc": [8e-4], "dt_ratio": [1]})
    assert ds["done"].all()
    assert np.isnan(ds["repose_ellipse"]).all()
    why = str(ds["reason_repose_ellipse"].values.ravel()[0])
    assert why.startswith("simulation failed: TimeStepError")


def test_a_failed_outcome_is_nan_with_its_reason(study):
    out, ds = study
    # 17 frames are fewer than the 5 windows of 10 that steady_state needs
    assert np.isnan(ds["settling_time"]).all()
    assert "need at least 5 windows" in str(ds["reason_settling_time"].values.ravel()[0])
    assert (ds["reason_coordination"] == "").all()
    path = plan_accuracy(out, **{k: v for k, v in TINY.items() if k != "progress"})[0].path
    values, reasons = analyse_run(path, settle=10.0)
    for name in ("repose_ellipse", "thickness", "mu1", "phi_max"):
        assert math.isnan(values[name])
        assert "no frame at or after settle = 10.0 s" in reasons[name]
    assert math.isnan(values["mu1_low"])
    assert "coordination" in reasons  # no production frames left for the contacts either


def test_parameters_are_checked():
    with pytest.raises(StudyError, match="at least 2 are needed"):
        plan_accuracy("x", seeds=[0])
    with pytest.raises(StudyError, match="tc: expected positive numbers"):
        plan_accuracy("x", tc=[0.0])
    with pytest.raises(StudyError, match="values repeat"):
        plan_accuracy("x", dt_ratio=[20, 20])


def test_another_matrix_in_the_same_folder_is_refused(study, cluster):
    out, _ = study
    with pytest.raises(StudyError, match="settle: 0.02 there, 0.03 now"):
        accuracy(out, scheduler=cluster, **{**TINY, "settle": 0.03})


def test_cli_runs_the_study(study, cluster, capsys):
    from granflow.cli import main

    out, _ = study
    argv = [
        "study",
        "accuracy",
        "-o",
        str(out),
        "--tc",
        "4e-4,8e-4",
        "--dt-ratio",
        "20",
        "--diameter-ratio",
        "15",
        "--settle",
        "0.02",
        "--duration",
        "0.06",
        "--frame-interval",
        "0.005",
        "--scheduler",
        cluster,
    ]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "4 runs, 4 already in" in text and "D/d = 15" in text and "noise σ" in text
    assert main(["study", "accuracy", "-o", str(out), "--seeds", "0"]) == 1
    assert "at least 2 are needed" in capsys.readouterr().out


def test_pareto_plot_and_table(study):
    from granflow.study import format_table, plot_pareto

    _, ds = study
    fig = plot_pareto(ds, ["repose_ellipse", "coordination"])
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == 2
    # one line per dt_ratio, one point per tc on it
    assert len(visible[0].lines) == 1 and len(visible[0].lines[0].get_xdata()) == 2
    text = format_table(ds)
    assert text.count("tc/20") == 2 and "(+0.0)" in text  # the reference is its own zero


def test_a_smaller_matrix_reads_the_store_and_keeps_the_rest(study, cluster, counted):
    out, first = study
    sub = accuracy(out, scheduler=cluster, **{**TINY, "tc": [8e-4]})
    assert counted == []
    assert sub.sizes["tc"] == 1
    np.testing.assert_array_equal(
        sub["coordination"].values, first["coordination"].sel(tc=[8e-4]).values
    )
    # the cells not asked for stay in the store
    stored = xr.open_dataset(pathlib.Path(out) / RESULTS)
    assert stored.sizes["tc"] == 2 and bool(stored["done"].all())


def _half_run(run):
    """What a kill half-way through ``run`` leaves: the first half, with its checkpoint."""
    from granflow.study._accuracy import _scene

    pathlib.Path(run.path).parent.mkdir(parents=True, exist_ok=True)
    gf.dem.simulate(
        _scene(run),
        run.path,
        duration=run.total / 2,
        dt=run.dt,
        snapshot_every=round(run.frame_interval / run.dt),
        progress=False,
        threads=1,
    )


def test_a_killed_run_is_continued_from_its_checkpoint(study, cluster, counted, tmp_path):
    out, first = study
    cell = {**TINY, "tc": [8e-4]}
    runs = plan_accuracy(tmp_path, **{k: v for k, v in cell.items() if k != "progress"})
    _half_run(runs[0])
    ds = accuracy(tmp_path, scheduler=cluster, **cell)
    assert sorted(counted, key=str) == sorted([("resume", runs[0].path), runs[1].path], key=str)
    # the engine resumes bit for bit: the outcomes equal the uninterrupted runs'
    for name in ("coordination", "overlap_max", "repose_ellipse"):
        np.testing.assert_array_equal(ds[name].values, first[name].sel(tc=[8e-4]).values)
    assert np.isfinite(ds["cpu_per_second"]).all()


def test_a_refused_checkpoint_starts_the_run_again(study, cluster, counted, tmp_path):
    import h5py

    out, first = study
    cell = {**TINY, "tc": [8e-4]}
    runs = plan_accuracy(tmp_path, **{k: v for k, v in cell.items() if k != "progress"})
    for run in runs:
        _half_run(run)
    with h5py.File(runs[0].path, "r+") as f:
        for slot in ("checkpoint_a", "checkpoint_b"):
            if slot in f["granflow"]:
                f["granflow"][slot]["touch"][...] = 7  # not a contact flag: refused
    ds = accuracy(tmp_path, scheduler=cluster, **cell)
    assert ("resume", runs[0].path) in counted and runs[0].path in counted
    np.testing.assert_array_equal(
        ds["coordination"].values, first["coordination"].sel(tc=[8e-4]).values
    )
    assert (ds["reason_coordination"] == "").all()
