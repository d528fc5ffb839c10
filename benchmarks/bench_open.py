"""``granflow bench open``: all fields of a reference-sized frame against its raw read.

The measure of issue 13: ``granflow.open(path).load()`` (the open, every variable of every
frame) against the raw h5py read of the arrays the fields need, per frame, on the
synthetic trajectory of ``bench_fields`` (65 863 beads, 248 000 contacts a frame). Four
files: with and without contacts (``bench_fields.without_contacts``), uncompressed and
gzip (the writer's default).

Two opens are timed. *cold*: the first open of the file in a process (the layout and
template caches of ``granflow.h5md`` and ``granflow.readers`` emptied before each pass);
*warm*: the file opened again, unchanged (the notebook case). Each pass is the raw read
then the two opens, best of ``--repeat`` passes; run it in alternating processes to
compare two checkouts (``PYTHONPATH=OTHER python benchmarks/bench_open.py --files DIR``)
and compare ratios of the same process (the machine is shared).

Usage: ``granflow bench open [--frames 10] [--repeat 3] [--beads N] [--files DIR] [--json OUT]``.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import tempfile
import time

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
if str(HERE) not in sys.path:  # bench_fields beside this file
    sys.path.insert(0, str(HERE))


def make_files(
    folder: pathlib.Path, n_frames: int, n_beads: int | None = None
) -> dict[str, pathlib.Path]:
    """The four benchmark files in ``folder`` (written once; seed 1)."""
    import bench_fields as bf

    folder.mkdir(parents=True, exist_ok=True)
    files = {}
    for comp in ("none", "gzip"):
        full = folder / f"contacts_{comp}.h5"
        bare = folder / f"nocontacts_{comp}.h5"
        if not full.is_file():
            bf.write_file(
                full,
                n_frames,
                np.random.default_rng(1),
                compression=comp,
                n_beads=n_beads or bf.N_BEADS,
            )
        if not bare.is_file():
            bf.without_contacts(full, bare)
        files[f"no contacts, {comp}"] = bare
        files[f"contacts, {comp}"] = full
    return files


def _forget_opened_files() -> None:
    """Empty the caches that make a reopen cheaper (absent in older checkouts)."""
    from granflow.h5md import source

    layouts = getattr(source, "_LAYOUTS", None)
    if layouts is not None:
        layouts.clear()
    try:
        from granflow.readers import _backend
    except ImportError:
        return
    templates = getattr(_backend, "_TEMPLATES", None)
    if templates is not None:
        templates.clear()


def time_file(path: pathlib.Path, repeat: int) -> dict[str, float]:
    """Seconds per frame: raw read, cold open + load, warm open + load (best of passes)."""
    import bench_fields as bf
    import h5py

    with h5py.File(path, "r") as f:
        n_frames = f["particles/beads/position/value"].shape[0]

    def raw():
        bf.read_raw(path, n_frames)

    def e2e():
        bf.open_and_load(path)

    def cold():
        _forget_opened_files()
        e2e()

    e2e()  # compile, page cache
    best = {"raw": np.inf, "cold": np.inf, "warm": np.inf}
    cpu = {"cold": np.inf, "warm": np.inf}
    for _ in range(repeat):
        for k, fn in (("raw", raw), ("cold", cold), ("warm", e2e)):
            t0 = time.perf_counter()
            c0 = time.process_time()
            fn()
            best[k] = min(best[k], (time.perf_counter() - t0) / n_frames)
            if k in cpu:
                cpu[k] = min(cpu[k], (time.process_time() - c0) / n_frames)
    return {
        "raw_s": best["raw"],
        "cold_s": best["cold"],
        "warm_s": best["warm"],
        "cold_x": best["cold"] / best["raw"],
        "warm_x": best["warm"] / best["raw"],
        "cold_cpu_s": cpu["cold"],
        "warm_cpu_s": cpu["warm"],
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="granflow bench open", description=__doc__.split("\n\n")[0])
    p.add_argument("--frames", type=int, default=10, help="frames of each file (default 10)")
    p.add_argument("--repeat", type=int, default=3, help="passes, best of (default 3)")
    p.add_argument("--beads", type=int, default=None, help="beads (default 65 863)")
    p.add_argument(
        "--files",
        type=pathlib.Path,
        default=None,
        help="keep the four files in this folder and reuse them (default: a temporary "
        "folder, removed at the end; ~0.4 GB)",
    )
    p.add_argument("--json", type=pathlib.Path, default=None, help="also write the figures here")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.files if args.files is not None else pathlib.Path(tmp)
        return _run(args, make_files(folder, args.frames, args.beads))


def _run(args, files) -> int:
    load0 = os.getloadavg()[0]
    rows = {}
    print(f"{'case':<22} {'raw ms':>8} {'cold ms':>8} {'x raw':>6} {'warm ms':>8} {'x raw':>6}")
    for name, path in files.items():
        r = rows[name] = time_file(path, args.repeat)
        print(
            f"{name:<22} {r['raw_s'] * 1e3:8.2f} {r['cold_s'] * 1e3:8.2f} {r['cold_x']:6.2f} "
            f"{r['warm_s'] * 1e3:8.2f} {r['warm_x']:6.2f}",
            flush=True,
        )
    load1 = os.getloadavg()[0]
    print(f"(per frame, best of {args.repeat}; load average {load0:.2f} -> {load1:.2f})")
    if args.json is not None:
        args.json.write_text(json.dumps({"load": [load0, load1], "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
