"""Issue 14 row 2: a full disk is one clear error; committed frames stay readable, resumable.

Needs a small file system: a 300 kB tmpfs, mounted when the tests run as root.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from .helpers import env

pytestmark = pytest.mark.skipif(
    not hasattr(os, "geteuid") or os.geteuid() != 0,
    reason="mounting the small tmpfs that fills up needs root",
)

RUN = textwrap.dedent("""
    import sys, granflow as gf
    scene = gf.Scene.drum(rpm=35, drum_diameter=0.03, drum_length=0.012, fill=0.3)
    gf.simulate(scene, sys.argv[1], duration=0.02, snapshot_every=100, progress=False)
""")


@pytest.fixture
def small_disk(tmp_path):
    mnt = tmp_path / "disk"
    mnt.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=350k", "tmpfs", str(mnt)],
        capture_output=True,
        text=True,
    )
    if done.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def test_disk_full_is_one_error_and_the_run_resumes(small_disk):
    import granflow as gf
    from granflow.h5md import has_checkpoint, n_frames

    path = small_disk / "run.h5"
    done = subprocess.run(
        [sys.executable, "-c", RUN, str(path)],
        capture_output=True,
        text=True,
        env=env(),
        timeout=300,
    )
    assert done.returncode == 1, done.stderr  # an exception, not a signal
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("granflow.errors.DiskFullError: ") and "no space left" in last
    assert "Segmentation" not in done.stderr and "dealloc" not in done.stderr
    frames = n_frames(path)
    assert frames >= 1 and has_checkpoint(path)
    with gf.open(path) as ds:
        assert ds.sizes["time"] == frames
    # the CLI says it in one line on stderr, exit status 2
    cli = subprocess.run(
        [sys.executable, "-m", "granflow.cli", "simulate", "--resume", str(path), "--no-progress"],
        capture_output=True,
        text=True,
        env=env(),
        timeout=300,
    )
    assert cli.returncode == 2, cli.stderr
    assert cli.stderr.count("\n") == 1 and "no space left on device" in cli.stderr
    # with room again, the run continues from its checkpoint
    subprocess.run(["mount", "-o", "remount,size=4m", str(small_disk)], check=True)
    cli = subprocess.run(
        [sys.executable, "-m", "granflow.cli", "simulate", "--resume", str(path), "--no-progress"],
        capture_output=True,
        text=True,
        env=env(),
        timeout=300,
    )
    assert cli.returncode == 0, cli.stderr
    assert n_frames(path) > frames
    with gf.open(path) as ds:
        assert abs(float(ds.time[-1]) - 0.02) < 1e-6


def _unforeseen(path):
    code = (
        "import granflow.h5md.writer as w\n"
        "w.TrajectoryWriter._require_space = lambda *a, **k: None\n" + RUN
    )
    return subprocess.run(
        [sys.executable, "-c", code, str(path)],
        capture_output=True,
        text=True,
        env=env(),
        timeout=300,
    )


def test_an_unforeseen_enospc_keeps_the_committed_frames(small_disk):
    """The space check bypassed (another process filled the disk mid-write)."""
    from granflow.h5md import H5MDSource, has_checkpoint

    path = small_disk / "run.h5"
    done = _unforeseen(path)
    lines = [ln for ln in done.stderr.splitlines() if ln.startswith("granflow.errors.")]
    assert lines and lines[-1].startswith("granflow.errors.DiskFullError: "), done.stderr[-2000:]
    with H5MDSource(path) as src:  # the file is as the last good flush left it
        assert src.n_frames >= 1
        for t in range(src.n_frames):
            src.read("position", t)
    assert has_checkpoint(path)


def test_an_unforeseen_enospc_exits_without_a_signal(small_disk):
    """HDF5 2.0 crashes (SIGSEGV, in its exit clean-up H5_term_library -> H5D_close) on a
    file whose flush failed with ENOSPC; the writer ends the process before that, with the
    interpreter's own status, and keeps h5py's dealloc errors off stderr."""
    import granflow as gf
    from granflow.h5md import n_frames

    path = small_disk / "run.h5"
    done = _unforeseen(path)
    assert done.returncode == 1, done.stderr[-2000:]  # the uncaught error's status
    assert "dealloc" not in done.stderr and "Segmentation" not in done.stderr
    assert done.stderr.strip().splitlines()[-1].startswith("granflow.errors.DiskFullError: ")
    assert n_frames(path) >= 1
    # the CLI: one line on stderr, exit status 2
    path.unlink()
    code = (
        "import sys, granflow.h5md.writer as w\n"
        "w.TrajectoryWriter._require_space = lambda *a, **k: None\n"
        "from granflow.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    cli = subprocess.run(
        [sys.executable, "-c", code, "simulate", "--drum-diameter", "0.03", "--drum-length",
         "0.012", "--fill", "0.3", "--duration", "0.02", "--snapshot-every", "100",
         "--no-progress", "-o", str(path)],
        capture_output=True, text=True, env=env(), timeout=300,
    )  # fmt: skip
    assert cli.returncode == 2, cli.stderr[-2000:]
    assert cli.stderr.count("\n") == 1 and "no space left on device" in cli.stderr
    with gf.open(path) as ds:  # the committed frames stay readable
        assert ds.sizes["time"] == n_frames(path) >= 1
    # with room again: the run continues in the file, or (when the cut-off write left a
    # slot HDF5 cannot rewrite) says so in one line, and continues from its last frame
    subprocess.run(["mount", "-o", "remount,size=4m", str(small_disk)], check=True)
    cli = subprocess.run(
        [sys.executable, "-m", "granflow.cli", "simulate", "--resume", str(path), "--no-progress"],
        capture_output=True,
        text=True,
        env=env(),
        timeout=300,
    )
    if cli.returncode:
        assert cli.returncode == 2 and cli.stderr.count("\n") == 1, cli.stderr
        assert "--from-run" in cli.stderr
        new = small_disk / "new.h5"
        cli = subprocess.run(
            [sys.executable, "-m", "granflow.cli", "simulate", "--from-run", str(path), "-o",
             str(new), "--duration", "0.002", "--snapshot-every", "500", "--no-progress"],
            capture_output=True, text=True, env=env(), timeout=300,
        )  # fmt: skip
        assert cli.returncode == 0, cli.stderr
    else:
        assert abs(float(gf.open(path).time[-1]) - 0.02) < 1e-6
