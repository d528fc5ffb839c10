"""Small writers and runs shared by the reliability tests (a few beads, a few frames)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np

N = 4


def frame(k: int, n: int = N) -> dict:
    """The keyword arguments of one ``TrajectoryWriter.append`` (deterministic in k)."""
    rng = np.random.default_rng(k)
    x = rng.uniform(-0.005, 0.005, size=(n, 3))
    return dict(
        position=x,
        velocity=rng.normal(size=(n, 3)),
        force=rng.normal(size=(n, 3)),
        pairs=np.array([[0, 1]]),
        pair_force=rng.normal(size=(1, 3)),
        pair_branch=rng.normal(size=(1, 3)),
        wall_bead=np.array([n - 1]),
        wall_id=np.array([-1]),
        wall_force=rng.normal(size=(1, 3)),
        wall_branch=rng.normal(size=(1, 3)),
        observables=dict(
            kinetic_energy=float(k),
            contact_count=1,
            wall_contact_count=1,
            head=0.0,
            shoulder=np.nan,
            centre_of_mass=x.mean(0),
        ),
    )


def writer(path, n: int = N, **kw):
    from granflow.h5md import TrajectoryWriter

    return TrajectoryWriter(
        path,
        radius=np.full(n, 1e-3),
        mass=np.full(n, 1e-5),
        species=np.zeros(n, int),
        scene_json="{}",
        parameters={"dt": 1e-6, "bead_diameter": 2e-3, "particle_density": 2500.0},
        period=None,
        box_edges=[0.02, 0.02, 0.02],
        angular_velocity=False,
        **kw,
    )


def write_file(path, frames: int = 3, n: int = N) -> None:
    with writer(path, n) as w:
        for k in range(frames):
            w.append(k * 10, k * 1e-5, **frame(k, n))
            w.write_checkpoint({"step": k * 10, "x": frame(k, n)["position"]})


def env() -> dict:
    """The environment of a child process: this worktree's granflow first."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    e = dict(os.environ)
    e["PYTHONPATH"] = root + os.pathsep + e.get("PYTHONPATH", "")
    return e


LIVE_WRITER = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {here!r})
    from helpers import writer, frame
    w = writer(sys.argv[1])
    k = 0
    w.append(0, 0.0, **frame(0)); w.write_checkpoint({{"step": 0}})
    print("ready", flush=True)
    frames = int(sys.argv[2])
    for k in range(1, frames):
        time.sleep(float(sys.argv[3]))
        w.append(10 * k, 1e-5 * k, **frame(k)); w.write_checkpoint({{"step": 10 * k}})
    if frames <= 1:
        sys.stdin.readline()  # hold the file open until the test says
    w.close()
    print("done", flush=True)
""")


def start_live_writer(path, frames: int = 1, pause: float = 0.0) -> subprocess.Popen:
    """A process that writes ``path`` (holding HDF5's lock); returns once it has a frame."""
    here = os.path.dirname(os.path.abspath(__file__))
    proc = subprocess.Popen(
        [sys.executable, "-c", LIVE_WRITER.format(here=here), str(path), str(frames), str(pause)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env(),
    )
    line = proc.stdout.readline()
    assert line.strip() == "ready", proc.stderr.read()
    return proc
