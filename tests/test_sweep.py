"""granflow sweep: the test space as chains of dask tasks, resumable, and open_sweep.

The end-to-end test runs a tiny three-speed sweep on a real dask.distributed LocalCluster
of two worker processes (through the command line), then kills one run and deletes
another and runs the sweep again on an existing cluster (``--scheduler``). The invariants:
each speed starts exactly from the last frame of the next slower speed's settling run,
each production run from its own settling run, finished files are reused untouched, and
a resumed or recomputed run equals the uninterrupted one bit for bit (the engine is
deterministic and resumes from its checkpoint).
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

import granflow as gf
from granflow.sweep import (
    SweepError,
    open_sweep,
    parse_rpm,
    plan,
    run_complete,
)
from granflow.sweep._manifest import check_manifest

TINY = {"drum_diameter": 0.048, "drum_length": 0.009, "fill": 0.35}


def _frames(path):
    with h5py.File(path, "r") as f:
        n = f["particles/beads/position/step"].shape[0]
        return (
            f["particles/beads/position/value"][:n],
            f["particles/beads/velocity/value"][:n],
            float(f["parameters"].attrs["drum_rpm"]),
        )


def test_parse_rpm_ranges_include_the_stop():
    assert parse_rpm("7:63:7") == [7, 14, 21, 28, 35, 42, 49, 56, 63]
    assert parse_rpm("35,7, 63") == [7, 35, 63]
    assert parse_rpm([21, 7.5]) == [7.5, 21]
    with pytest.raises(SweepError, match=r"--rpm '7:63': expected start:stop:step"):
        parse_rpm("7:63")
    with pytest.raises(SweepError, match=r"expected at least one positive speed in rpm"):
        parse_rpm("0,7")
    with pytest.raises(SweepError, match=r"speeds repeat"):
        parse_rpm("7,7")


def test_plan_chains_and_folders(tmp_path):
    (one,) = plan("7:21:7", tmp_path, scene=TINY)
    assert [s.rpm for s in one] == [7, 14, 21]
    assert one[1].settle_path == str(tmp_path / "settle" / "rpm014.h5")
    assert one[1].run_path == str(tmp_path / "rpm014.h5")
    two = plan([7, 14], tmp_path, seeds=(0, 3))
    assert two[1][0].run_path == str(tmp_path / "seed3" / "rpm007.h5")
    with pytest.raises(SweepError, match=r"scene parameters \['rpm'\] are set by the sweep"):
        plan([7], tmp_path, scene={"rpm": 5})
    with pytest.raises(SweepError, match="settle and duration must be positive"):
        plan([7], tmp_path, duration=0)


def test_public_names_and_a_light_import():
    import subprocess
    import sys

    import granflow.sweep as gs

    for name in gs.__all__:
        assert getattr(gs, name) is not None, name
    assert gs.MANIFEST == "sweep.json" and gs.REFERENCE_RPM[0] == 7
    assert gs.open_sweep is gf.open_sweep
    # the sweep's own parser imports neither the readers (MDAnalysis) nor the report
    code = (
        "import argparse, sys, granflow.sweep; "
        "granflow.sweep.add_parser(argparse.ArgumentParser().add_subparsers()); "
        "bad = [m for m in ('MDAnalysis', 'granflow.readers', 'granflow.report') "
        "if m in sys.modules]; assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_manifest_is_written_and_checked(tmp_path):
    from granflow.sweep._manifest import write_manifest

    chains = plan([7, 14], tmp_path, scene=TINY, settle=0.01, duration=0.01)
    path = write_manifest(tmp_path, chains)
    data = json.loads(path.read_text())
    assert path.name == gf.sweep.MANIFEST
    assert data["format"] == "granflow.sweep" and data["rpm"] == [7, 14] and data["seeds"] == [0]
    write_manifest(tmp_path, plan([7, 14, 21], tmp_path, scene=TINY, settle=0.01, duration=0.01))
    with pytest.raises(SweepError, match=r"other parameters \(settle: 0.01 there, 0.02 now\)"):
        write_manifest(tmp_path, plan([7, 14], tmp_path, scene=TINY, settle=0.02, duration=0.01))
    assert json.loads(path.read_text())["rpm"] == [7, 14, 21]  # a refusal writes nothing


def test_manifest_refuses_another_sweep_in_the_same_folder(tmp_path):
    old = {
        "scene": TINY,
        "settle": 0.01,
        "duration": 0.01,
        "snapshot_every": 1000,
        "settle_snapshot_every": 1000,
        "dt": None,
        "rpm": [7, 14],
    }
    (tmp_path / "sweep.json").write_text(json.dumps(old))
    check_manifest(tmp_path / "sweep.json", dict(old))  # same parameters: resumes
    with pytest.raises(
        SweepError,
        match=r"holds a sweep with other parameters \(duration: "
        r"0.01 there, 0.02 now\); resume it with the same",
    ):
        check_manifest(tmp_path / "sweep.json", {**old, "duration": 0.02})
    check_manifest(tmp_path / "sweep.json", {**old, "rpm": [7, 14, 21]})  # extends: fine
    check_manifest(tmp_path / "sweep.json", {**old, "rpm": [7]})
    with pytest.raises(
        SweepError,
        match=r"holds a sweep of \[7, 14\] rpm; \[7, 10, 14\] rpm "
        r"would change the starting state",
    ):
        check_manifest(tmp_path / "sweep.json", {**old, "rpm": [7, 10, 14]})


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """A three-speed sweep through the CLI on a LocalCluster of 2 worker processes."""
    from granflow.cli import main

    out = tmp_path_factory.mktemp("sweep")
    argv = [
        "sweep",
        "--rpm",
        "20:60:20",
        "-o",
        str(out),
        "--settle",
        "0.004",
        "--duration",
        "0.004",
        "--snapshot-every",
        "500",
        "--workers",
        "2",
        "--threads",
        "1",
        "--drum-diameter",
        "0.048",
        "--drum-length",
        "0.009",
        "--fill",
        "0.35",
        "--seeds",
        "2",
    ]
    assert main(argv) == 0
    return out


def test_each_speed_starts_from_the_settled_state_of_the_next_slower(swept):
    speeds = [20, 40, 60]
    for k, rpm in enumerate(speeds):
        settle = swept / "settle" / f"rpm{rpm:03d}.h5"
        run = swept / f"rpm{rpm:03d}.h5"
        assert run_complete(settle, 0.004) and run_complete(run, 0.004)
        pos_s, vel_s, rpm_s = _frames(settle)
        pos_r, vel_r, rpm_r = _frames(run)
        assert rpm_s == rpm_r == rpm
        # the production run starts exactly where its settling run ended
        np.testing.assert_array_equal(pos_r[0], pos_s[-1])
        np.testing.assert_array_equal(vel_r[0], vel_s[-1])
        if k:
            prev, prev_vel, _ = _frames(swept / "settle" / f"rpm{speeds[k - 1]:03d}.h5")
            np.testing.assert_array_equal(pos_s[0], prev[-1])
            np.testing.assert_array_equal(vel_s[0], prev_vel[-1])
    first, _, _ = _frames(swept / "settle" / "rpm020.h5")
    grid = gf.Scene.drum(rpm=20, seed=2, **TINY)
    np.testing.assert_array_equal(first[0], grid.positions)  # the chain starts on the grid
    manifest = json.loads((swept / "sweep.json").read_text())
    assert manifest["rpm"] == speeds and manifest["seeds"] == [2] and manifest["scene"] == TINY


def test_open_sweep_stacks_the_speeds(swept):
    assert gf.open_sweep is open_sweep  # the lazy top-level name
    ds = gf.open_sweep(swept, bin_size=2.5)
    assert list(ds["rpm"].values) == [20, 40, 60] and ds["rpm"].attrs["units"] == "rpm"
    assert ds["pressure"].dims[:2] == ("rpm", "time")
    # each run's own times: one coordinate, as every run here starts at t = 0
    assert float(ds["time"][0]) == 0.0 and ds["run_time"].dims == ("time",)
    for rpm in (20, 40, 60):
        one = gf.open(swept / f"rpm{rpm:03d}.h5", bin_size=2.5)
        np.testing.assert_array_equal(
            ds["bead_count"].sel(rpm=rpm).values, one["bead_count"].values
        )
    with pytest.raises(SweepError, match=r"runs share the speed\(s\) \[20.0\] rpm"):
        open_sweep([swept / "rpm020.h5", swept / "rpm020.h5"])


def test_open_of_several_runs_is_open_sweep(swept):
    paths = [swept / f"rpm{rpm:03d}.h5" for rpm in (60, 20, 40)]
    several = gf.open(paths, bin_size=2.5)
    stacked = gf.open_sweep(paths, bin_size=2.5)
    assert list(several["rpm"].values) == [20, 40, 60]
    np.testing.assert_array_equal(several["bead_count"].values, stacked["bead_count"].values)
    # the accessor is there without importing granflow.plot by hand
    assert several.granflow.quantity("speed").dims[:2] == ("rpm", "time")
    with pytest.raises(TypeError, match=r"frames= selects snapshots of one run"):
        gf.open(paths, frames=[0])


def test_a_killed_sweep_resumes_and_loses_nothing(swept):
    from distributed import LocalCluster

    from granflow.cli import main

    keep = swept / "rpm020.h5"
    killed = swept / "rpm040.h5"
    deleted = swept / "rpm060.h5"
    before = {p: _frames(p) for p in (keep, killed, deleted)}
    mtime = keep.stat().st_mtime_ns
    # a kill in the middle: the run file holds only its first part
    gf.simulate(
        gf.Scene.from_run(swept / "settle" / "rpm040.h5"),
        killed,
        duration=0.002,
        snapshot_every=500,
        progress=False,
        overwrite=True,
    )
    assert not run_complete(killed, 0.004)
    deleted.unlink()
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        argv = [
            "sweep",
            "--rpm",
            "20:60:20",
            "-o",
            str(swept),
            "--settle",
            "0.004",
            "--duration",
            "0.004",
            "--snapshot-every",
            "500",
            "--threads",
            "1",
            "--drum-diameter",
            "0.048",
            "--drum-length",
            "0.009",
            "--fill",
            "0.35",
            "--seeds",
            "2",
            "--scheduler",
            cluster.scheduler_address,
        ]
        assert main(argv) == 0
    assert keep.stat().st_mtime_ns == mtime  # finished: reused untouched
    for p in (killed, deleted):
        pos, vel, rpm = _frames(p)
        np.testing.assert_array_equal(pos, before[p][0])
        np.testing.assert_array_equal(vel, before[p][1])
    # other parameters in the same folder are refused, through the CLI as a one-line error
    assert main(["sweep", "--rpm", "20:60:20", "-o", str(swept), "--duration", "1"]) == 2


def test_run_complete_rules(tmp_path):
    assert not run_complete(tmp_path / "missing.h5", 1.0)
    (tmp_path / "junk.h5").write_text("not hdf5")
    assert not run_complete(tmp_path / "junk.h5", 1.0)


def test_report_of_a_sweep_folder(swept, tmp_path):
    from granflow.cli import main
    from granflow.report import FIGURES

    out = tmp_path / "report"
    assert (
        main(["report", str(swept), "-o", str(out), "-q", "--first-frame", "0", "--window", "3"])
        == 0
    )
    text = (out / "index.html").read_text(encoding="utf-8")
    assert "20, 40, 60 rpm" in text
    for name in FIGURES:
        assert f'id="{name}"' in text  # an image or a note for every figure
    assert (out / "map_speed.png").is_file() and (out / "settling.png").is_file()


def test_a_sweep_killed_by_sigkill_continues_and_equals_an_uninterrupted_one(tmp_path):
    """Kill the whole `granflow sweep` process (SIGKILL) as soon as the 40 rpm bed has
    settled, run the same command again: every run completes and equals, bit for bit, the
    runs of a sweep that was never interrupted.

    The kill point is fixed by the chain, not by timing: at that instant the 20 and 40 rpm
    settling runs are complete and the 60 rpm run cannot be (it starts from the 60 rpm
    settling run, which starts from the 40 rpm one). Killing after the first production
    run instead left nothing to resume once the engine got faster (the other runs could
    all finish first)."""
    import os
    import signal
    import subprocess
    import sys

    from granflow.cli import main

    def argv(out):
        return [
            "sweep",
            "--rpm",
            "20:60:20",
            "-o",
            str(out),
            "--settle",
            "0.01",
            "--duration",
            "0.04",
            "--snapshot-every",
            "500",
            "--workers",
            "2",
            "--threads",
            "1",
            "--drum-diameter",
            "0.048",
            "--drum-length",
            "0.009",
            "--fill",
            "0.35",
        ]

    killed = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "granflow.cli", *argv(killed)], stdout=subprocess.PIPE, text=True
    )
    try:
        for line in proc.stdout:
            if "settled 40 rpm" in line:
                break
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
    runs = [killed / f"rpm{r:03d}.h5" for r in (20, 40, 60)]
    settles = [killed / "settle" / f"rpm{r:03d}.h5" for r in (20, 40, 60)]
    done = [run_complete(p, 0.04) for p in runs] + [run_complete(p, 0.01) for p in settles]
    assert done[3] and done[4] and not done[2]  # killed mid-sweep: 20 and 40 rpm settled
    assert main(argv(killed)) == 0
    fresh = tmp_path / "fresh"
    assert main(argv(fresh)) == 0
    for p in runs + settles:
        q = fresh / p.relative_to(killed)
        for a, b in zip(_frames(p)[:2], _frames(q)[:2]):
            np.testing.assert_array_equal(a, b)


def test_open_sweep_pads_a_shorter_run_with_nan(swept, tmp_path):
    short = tmp_path / "rpm050.h5"
    gf.simulate(
        gf.Scene.from_run(swept / "settle" / "rpm040.h5", rpm=50),
        short,
        duration=0.002,
        snapshot_every=500,
        progress=False,
    )
    ds = open_sweep([swept / "rpm020.h5", short])
    n_long = gf.open(swept / "rpm020.h5").sizes["time"]
    n_short = gf.open(short).sizes["time"]
    assert n_short < n_long and ds.sizes["time"] == n_long
    density = ds["density"].sel(rpm=50)
    assert density.isel(time=slice(n_short, None)).isnull().all()
    assert density.isel(time=slice(0, n_short)).notnull().any()


def test_open_sweep_refuses_runs_of_different_drums(swept, tmp_path):
    other = tmp_path / "rpm030.h5"
    gf.simulate(
        gf.Scene.drum(rpm=30, drum_diameter=0.06, drum_length=0.009, fill=0.3),
        other,
        duration=0.001,
        snapshot_every=500,
        progress=False,
    )
    with pytest.raises(
        SweepError,
        match=r"rpm030\.h5: its bin grid along x differs from .*"
        r"rpm020\.h5's \(\d+ vs \d+ bins\); a sweep needs runs "
        r"of the same drum",
    ):
        open_sweep([swept / "rpm020.h5", other])


def test_a_run_killed_before_its_first_checkpoint_starts_again(tmp_path):
    """A run file with its initial frame but no complete checkpoint (killed between the
    two) holds nothing that starting again does not rewrite: the sweep starts it again and
    the result equals a run that was never interrupted."""
    from granflow.sweep import RunSpec
    from granflow.sweep._run import _simulate

    scene = gf.Scene.drum(rpm=20, seed=2, **TINY)
    spec = RunSpec(
        rpm=20,
        seed=2,
        index=0,
        settle_path="",
        run_path="",
        settle=0.0,
        duration=0.002,
        snapshot_every=500,
        settle_snapshot_every=500,
        dt=None,
        threads=1,
    )
    fresh, killed = tmp_path / "fresh.h5", tmp_path / "killed.h5"
    _simulate(scene, fresh, 0.002, spec, 500)
    gf.simulate(scene, killed, duration=0.002, snapshot_every=500, progress=False, threads=1)
    from granflow.h5md import TrajectoryWriter

    w = TrajectoryWriter.resume(killed)
    w._truncate_partial(1)  # only the initial frame is left ...
    w.close()
    assert not run_complete(killed, 0.002)
    with h5py.File(killed, "r+") as f:  # ... and no checkpoint completed
        for slot in ("granflow/checkpoint_a", "granflow/checkpoint_b"):
            if slot in f:
                f[slot].attrs["complete"] = False
    assert _simulate(scene, killed, 0.002, spec, 500) == str(killed)
    for a, b in zip(_frames(killed)[:2], _frames(fresh)[:2]):
        np.testing.assert_array_equal(a, b)


def test_a_refused_sweep_exits_2_with_one_line_on_stderr(tmp_path, capsys):
    """Like every other command (issue 14): a refusal is exit status 2, one stderr line."""
    from granflow.cli import main

    assert main(["sweep", "--rpm", "35,35", "-o", str(tmp_path / "sw")]) == 2
    out, err = capsys.readouterr()
    assert err.count("\n") == 1 and err.startswith("granflow sweep: error: ")
    assert "speeds repeat" in err and out == ""
