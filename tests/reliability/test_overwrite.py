"""Issue 14 row 1: overwriting a live run is refused before the file is touched."""

from __future__ import annotations

import os

import numpy as np
import pytest

from granflow.errors import LiveRunError, TrajectoryFormatError
from granflow.h5md import H5MDSource, TrajectoryWriter, n_frames

from .helpers import frame, start_live_writer, write_file, writer


def test_overwrite_of_a_live_run_is_refused_and_the_run_survives(tmp_path):
    path = tmp_path / "run.h5"
    proc = start_live_writer(path)
    try:
        size = path.stat().st_size
        with pytest.raises(LiveRunError, match="being written by a running process"):
            writer(path, overwrite=True)
        assert path.stat().st_size == size  # not truncated
        with pytest.raises(LiveRunError, match="wait for that run"):
            TrajectoryWriter.resume(path)
    finally:
        proc.stdin.write("\n")
        proc.stdin.close()
        out = proc.stdout.read()
        assert proc.wait(30) == 0, proc.stderr.read()
    assert "done" in out
    assert n_frames(path) == 1
    with H5MDSource(path) as src:
        np.testing.assert_array_equal(src.read("position", 0), frame(0)["position"])
    # no temporary file left behind
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.h5"]


def test_resume_message_never_suggests_overwrite(tmp_path):
    path = tmp_path / "run.h5"
    proc = start_live_writer(path)
    try:
        with pytest.raises(LiveRunError) as info:
            TrajectoryWriter.resume(path)
        assert "--overwrite" not in str(info.value)
    finally:
        proc.stdin.write("\n")
        proc.stdin.close()
        proc.wait(30)


def test_overwrite_of_a_finished_run_replaces_it_atomically(tmp_path):
    path = tmp_path / "run.h5"
    write_file(path, frames=3)
    with writer(path, overwrite=True) as w:
        w.append(0, 0.0, **frame(7))
    assert n_frames(path) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.h5"]


def test_a_run_notices_its_file_was_replaced(tmp_path):
    path = tmp_path / "run.h5"
    w = writer(path)
    w.append(0, 0.0, **frame(0))
    other = tmp_path / "other.h5"
    write_file(other, frames=1)
    os.replace(other, path)
    with pytest.raises(LiveRunError, match="replaced by another file"):
        w.append(10, 1e-5, **frame(1))
    w.close()
    assert n_frames(path) == 1  # the replacing file is untouched


def test_a_run_notices_its_file_was_deleted(tmp_path):
    path = tmp_path / "run.h5"
    w = writer(path)
    w.append(0, 0.0, **frame(0))
    path.unlink()
    with pytest.raises(LiveRunError, match="was deleted"):
        w.append(10, 1e-5, **frame(1))
    w.close()


def test_overwrite_of_a_device_node_is_refused(tmp_path):
    with pytest.raises(TrajectoryFormatError, match="not a regular file"):
        writer("/dev/null", overwrite=True)
    assert os.path.exists("/dev/null") and not os.path.isfile("/dev/null")


def _cli(*args):
    import subprocess
    import sys

    from .helpers import env

    return subprocess.run(
        [sys.executable, "-m", "granflow.cli", "simulate", *map(str, args)],
        capture_output=True,
        text=True,
        env=env(),
        timeout=120,
    )


def test_cli_refuses_overwrite_and_resume_of_a_live_run_in_one_line(tmp_path):
    path = tmp_path / "run.h5"
    proc = start_live_writer(path)
    try:
        size = path.stat().st_size
        done = _cli("--duration", "0.001", "-o", path, "--overwrite", "--no-progress")
        assert done.returncode == 2, done.stderr
        assert done.stderr.count("\n") == 1 and "being written by a running" in done.stderr
        assert path.stat().st_size == size
        done = _cli("--resume", path, "--no-progress")
        assert done.returncode == 2 and done.stderr.count("\n") == 1
        assert "--overwrite" not in done.stderr
    finally:
        proc.stdin.write("\n")
        proc.stdin.close()
        assert proc.wait(30) == 0
    assert n_frames(path) == 1


def test_cli_output_onto_a_device_node_is_one_line(tmp_path):
    done = _cli("--duration", "0.001", "-o", "/dev/null", "--overwrite", "--no-progress")
    assert done.returncode == 2 and done.stderr.count("\n") == 1
    assert "not a regular file" in done.stderr


def test_a_chdir_is_not_a_replacement(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    w = writer("run.h5")
    w.append(0, 0.0, **frame(0))
    monkeypatch.chdir("/")
    w.append(10, 1e-5, **frame(1))
    w.close()
    assert n_frames(tmp_path / "run.h5") == 2
