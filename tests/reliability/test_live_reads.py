"""Issue 14 rows 4 and 5: reading a live run, in other processes and in this one."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

import granflow as gf
from granflow.errors import ConcurrentWriteWarning
from granflow.h5md import H5MDSource, n_frames

from .helpers import N, env, frame, start_live_writer

HERE = os.path.dirname(os.path.abspath(__file__))


def _readers(path, n: int, seconds: float) -> list[dict]:
    procs = [
        subprocess.Popen(
            [sys.executable, os.path.join(HERE, "live_reader.py"), str(path), str(seconds), str(N)],
            stdout=subprocess.PIPE,
            text=True,
            env=env(),
        )
        for _ in range(n)
    ]
    return [json.loads(p.communicate(timeout=120)[0]) for p in procs]


def test_committed_frames_of_a_live_run_read_correctly_or_not_at_all(tmp_path):
    path = tmp_path / "run.h5"
    writer = start_live_writer(path, frames=300, pause=0.01)
    try:
        results = _readers(path, 2, 4.0)
    finally:
        assert writer.wait(120) == 0, writer.stderr.read()
    good = sum(r["good"] for r in results)
    assert good > 1000, results  # many reads, and the run really was live
    for r in results:
        assert r["n_wrong"] == 0, r  # never a zeroed or stale frame
        assert not [k for k in r["errors"] if k.startswith("UNDOCUMENTED")], r
        # errors are rare: an open or a read that met the writer mid-flush
        assert sum(r["errors"].values()) <= max(5, r["opens"] // 4), r


def test_reopening_a_file_another_dataset_holds(tmp_path):
    path = tmp_path / "run.h5"
    writer = start_live_writer(path)  # holds the lock, one frame
    try:
        with pytest.warns(ConcurrentWriteWarning, match="open for writing"):
            first = H5MDSource(path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConcurrentWriteWarning)
            second = H5MDSource(path)
        np.testing.assert_array_equal(second.read("position", 0), frame(0)["position"])
        second.close()
    finally:
        writer.stdin.write("\n")
        writer.stdin.close()
        assert writer.wait(30) == 0
    # the run has ended but the first handle is still open without locking
    with pytest.warns(ConcurrentWriteWarning, match=r"close the first Dataset \(ds.close\(\)\)"):
        again = H5MDSource(path)
    np.testing.assert_array_equal(again.read("position", 0), frame(0)["position"])
    again.close()
    first.close()
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConcurrentWriteWarning)  # a clean open now
        with H5MDSource(path) as src:
            assert src.n_frames == n_frames(path) == 1


def test_granflow_open_then_universe_of_a_finished_live_run(tmp_path):
    path = tmp_path / "run.h5"
    writer = start_live_writer(path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConcurrentWriteWarning)
            ds = gf.open(path, bead_diameter=2e-3, particle_density=2500.0)
    finally:
        writer.stdin.write("\n")
        writer.stdin.close()
        assert writer.wait(30) == 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConcurrentWriteWarning)
        from granflow.readers import universe

        u = universe(path)
        assert u.trajectory.n_frames == 1
        u.trajectory.close()
    ds.close()
