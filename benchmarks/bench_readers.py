"""``granflow bench readers``: seconds per frame to read, stream and compute fields, vs raw h5py.

``granflow bench readers [--beads 65863] [--contacts 250000] [--frames 4]`` (or
``python benchmarks/bench_readers.py``) writes a synthetic trajectory of the reference's
size with granflow's own writer (random beads in the lower half of a 450 mm drum, touching
pairs), then times, per frame:

* raw h5py reads of position, velocity and the frame's contact records (the floor),
* :class:`~granflow.readers.H5MDSource` (validated, SI, float64),
* the MDAnalysis Universe iteration, with and without contacts,
* :func:`granflow.open` all variables frame by frame (lazy), in one block
  (``ds.load()``), and with dask (``chunks={"time": frames}``),

and reports each as a ratio to the raw read, with the peak traced memory of streaming
frame by frame. Timings are the best of ``--repeat`` runs on the current machine.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import tracemalloc

import h5py
import numpy as np


def _write(path, n, m, frames, seed=0):
    from granflow.h5md import TrajectoryWriter

    R, P, D = 0.225, 0.024, 0.003
    rng = np.random.default_rng(seed)
    with TrajectoryWriter(
        path,
        radius=np.full(n, D / 2),
        mass=np.full(n, 2500 * np.pi / 6 * D**3),
        species=np.zeros(n, np.int32),
        scene_json="{}",
        parameters=dict(
            bead_diameter=D,
            particle_density=2500.0,
            period=P,
            drum_radius=R,
            drum_rpm=35.0,
            gravity=[0.0, 0.0, -9.81],
            dt=1e-6,
        ),
        period=P,
        box_edges=[2 * R, P, 2 * R],
        angular_velocity=False,
        overwrite=True,
    ) as w:
        for k in range(frames):
            r = R * 0.95 * np.sqrt(rng.uniform(0, 1, n))
            th = rng.uniform(np.pi, 2 * np.pi, n)
            x = np.c_[r * np.cos(th), rng.uniform(0, P, n), r * np.sin(th)]
            b = rng.integers(1, n, m)
            a = np.maximum(b - rng.integers(1, 50, m), 0)
            # the layout lists each pair once, sorted by (alpha, beta): a few of the m
            # random pairs repeat and are dropped
            a, b = np.unique(np.c_[a, b], axis=0).T
            br = x[a] - x[b]
            br[:, 1] -= P * np.round(br[:, 1] / P)
            br *= D / np.linalg.norm(br, axis=1)[:, None]
            w.append(
                1000 * k,
                1e-3 * k,
                position=x,
                velocity=rng.normal(size=(n, 3)) * 0.1,
                force=np.zeros((n, 3)),
                pairs=np.c_[a, b].astype(np.int32),
                pair_force=0.1 * br,
                pair_branch=br,
                wall_bead=np.arange(100),
                wall_id=np.full(100, -1),
                wall_force=np.ones((100, 3)),
                wall_branch=np.full((100, 3), 1e-3),
                observables=dict(
                    kinetic_energy=0.0,
                    contact_count=len(a),
                    wall_contact_count=100,
                    head=0.0,
                    shoulder=0.0,
                    centre_of_mass=x.mean(0),
                ),
            )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="granflow bench readers", description=__doc__.splitlines()[0])
    ap.add_argument("--beads", type=int, default=65863)
    ap.add_argument("--contacts", type=int, default=250_000)
    ap.add_argument("--frames", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--path", default=None, help="reuse or write this file")
    args = ap.parse_args(argv)

    import granflow
    import granflow.readers as gr

    tmp = None
    path = args.path
    if path is None:
        tmp = tempfile.TemporaryDirectory()
        path = os.path.join(tmp.name, "bench.h5")
    if not os.path.exists(path):
        _write(path, args.beads, args.contacts, args.frames)
    T = gr.H5MDSource(path).n_frames

    def raw():
        with h5py.File(path) as f:
            off = f["contacts/bead_bead/offset"][()]
            cnt = f["contacts/bead_bead/count"][()]
            for t in range(T):
                f["particles/beads/position/value"][t]
                f["particles/beads/velocity/value"][t]
                sl = slice(off[t], off[t] + cnt[t])
                for name in ("pairs", "force", "branch"):
                    f[f"contacts/bead_bead/{name}"][sl]

    def source():
        with gr.H5MDSource(path) as src:
            for t in range(T):
                src.read_frame(t)
                src.read_contacts(t)

    def universe(contacts):
        u = gr.universe(path, contacts=contacts)
        for _ in u.trajectory:
            pass

    def lazy():
        ds = granflow.open(path)
        for t in range(T):
            ds.isel(time=t).load()

    def block():
        granflow.open(path).load()

    def dask():
        granflow.open(path, chunks={"time": T}).compute(scheduler="threads")

    lazy()  # compile / warm the numba caches and the OS page cache
    rows = [
        ("raw h5py: position, velocity, contacts", raw),
        ("H5MDSource: read_frame + read_contacts", source),
        ("MDAnalysis Universe, with contacts", lambda: universe(True)),
        ("MDAnalysis Universe, no contacts", lambda: universe(False)),
        ("granflow.open, frame by frame", lazy),
        ("granflow.open(...).load(), one block", block),
        (f"granflow.open(chunks={{'time': {T}}}), dask", dask),
    ]
    times = {}
    for name, fn in rows:
        best = np.inf
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - t0)
        times[name] = best / T
    tracemalloc.start()
    lazy()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    base = times[rows[0][0]]
    print(
        f"{args.beads} beads, {args.contacts} contacts a frame, {T} frames "
        f"({os.path.getsize(path) / 1e6:.0f} MB)"
    )
    print(f"{'what':44s} {'ms/frame':>9s} {'x raw':>7s}")
    for name, t in times.items():
        print(f"{name:44s} {t * 1e3:9.1f} {t / base:7.2f}")
    print(f"peak traced memory, streaming frame by frame: {peak / 1e6:.1f} MB")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
