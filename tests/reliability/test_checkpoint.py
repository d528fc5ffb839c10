"""Issue 14 row 7: damaged checkpoint arrays are refused before any kernel sees them."""

from __future__ import annotations

import subprocess
import sys

import h5py
import numpy as np
import pytest

import granflow as gf
from granflow.errors import CheckpointError
from granflow.h5md import layout, n_frames, read_checkpoint
from granflow.h5md.checkpoint import check_state, complete_slots

from .helpers import env


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A finished 3-frame run (both checkpoint slots complete)."""
    path = tmp_path_factory.mktemp("ckpt") / "run.h5"
    scene = gf.Scene.drum(rpm=35, drum_diameter=0.03, drum_length=0.012, fill=0.3)
    gf.simulate(scene, path, duration=0.002, snapshot_every=500, progress=False)
    return path


def _damaged(run, tmp_path, key, damage):
    path = tmp_path / "damaged.h5"
    path.write_bytes(run.read_bytes())
    with h5py.File(path, "r+") as f:
        slot = f[complete_slots(f)[-1][1]]
        value = damage(slot[key][()])
        del slot[key]
        slot[key] = value
    return path


DAMAGE = {
    "nbr out of range": ("nbr", lambda a: a + 10**6, "outside"),
    "negative nbr": ("nbr", lambda a: a - 10**6, "outside"),
    "truncated v": ("v", lambda a: a[:-3], "shape"),
    "truncated touch": ("touch", lambda a: a[:-1], "shape"),
    "NaN in x": (
        "x",
        lambda a: np.where(np.arange(a.size).reshape(a.shape) == 4, np.nan, a),
        "NaN",
    ),
    "start past nbr": ("start", lambda a: a * 2 + 1, "offsets|ends at"),
    "float nbr": ("nbr", lambda a: a.astype(float), "integers"),
}


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_damaged_checkpoint_is_refused_and_the_previous_slot_offered(run, tmp_path, case):
    key, damage, words = DAMAGE[case]
    path = _damaged(run, tmp_path, key, damage)
    # a child process: without the check these were SIGSEGV / SIGABRT
    code = (
        "import sys, granflow as gf\n"
        "gf.simulate(None, sys.argv[1], duration=0.003, resume=True, progress=False)"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(path)],
        capture_output=True,
        text=True,
        env=env(),
        timeout=300,
    )
    assert done.returncode == 1, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("granflow.errors.CheckpointError"), last
    assert repr(key) in last and "--previous-checkpoint" in last
    import re

    assert re.search(words, last), last
    with pytest.raises(CheckpointError):
        read_checkpoint(path)


def test_cli_resumes_from_the_previous_slot(run, tmp_path):
    path = _damaged(run, tmp_path, "nbr", lambda a: a + 10**6)
    cmd = [
        sys.executable,
        "-m",
        "granflow.cli",
        "simulate",
        "--resume",
        str(path),
        "--duration",
        "0.0025",
        "--no-progress",
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, env=env(), timeout=300)
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert "--previous-checkpoint" in done.stderr
    done = subprocess.run(
        cmd + ["--previous-checkpoint"], capture_output=True, text=True, env=env(), timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert n_frames(path) == 4  # frames 0, 500, 1000 (recomputed), 1250
    from granflow.h5md import H5MDSource

    with H5MDSource(run) as a, H5MDSource(path) as b:  # the recomputed frame is bit-identical
        np.testing.assert_array_equal(a.read("position", 2), b.read("position", 2))


def test_check_state_accepts_the_engine_state(run):
    state = read_checkpoint(run)
    with h5py.File(run) as f:
        n = f[layout.PARTICLES]["radius"].shape[0]
    check_state(state, n, "here")
    with pytest.raises(CheckpointError, match="'order' is not a permutation"):
        check_state({**state, "order": np.zeros(n, int)}, n, "here")
    with pytest.raises(CheckpointError, match="'bead_order' is not a permutation"):
        check_state({**state, "bead_order": np.arange(n + 1)}, n, "here")
    with pytest.raises(CheckpointError, match="'dt' is -1.0"):
        check_state({**state, "dt": -1.0}, n, "here")


def test_resume_of_a_file_with_a_non_utf8_scene_is_a_documented_error(run, tmp_path):
    from granflow.errors import TrajectoryFormatError
    from granflow.h5md import TrajectoryWriter

    path = tmp_path / "bad.h5"
    path.write_bytes(run.read_bytes())
    with h5py.File(path, "r+") as f:
        del f[layout.SCENE]
        f[layout.SCENE] = np.bytes_(b"\xff\xfe{}")
        f[layout.SCENE].attrs["x"] = 1
    with h5py.File(path, "r+") as f:  # a variable-length UTF-8 string with bad bytes
        del f[layout.SCENE]
        f.create_dataset(layout.SCENE, data=b"\xff\xfe{}", dtype=h5py.string_dtype("utf-8"))
    with pytest.raises(TrajectoryFormatError, match="readable dataset"):
        TrajectoryWriter.resume(path)
