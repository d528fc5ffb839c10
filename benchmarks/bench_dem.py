"""granflow bench dem: DEM speed on the scaled drum, and the cost of accuracy.

Speed: particle-steps per second on the scaled drum of the peers benchmark (drum 150 mm,
beads 3 mm, period 24 mm, 7320 beads, 35 rpm, dt = 1.23e-6 s, full physics: friction,
tangential history, rotating drum wall) from a flowing state, with 1 and 2 threads. The
flowing state is made once (0.6 s simulated from the grid, at tc/25) and cached under
``benchmarks/results/`` (git-ignored).

Accuracy: realised restitution and contact duration of two-body collisions (bead-bead,
bead-flat wall, bead-drum; linear and no-tension laws) against the requested en and tc,
for tc/dt = 10, 20, 50, 100.

LAMMPS: where ``lmp`` is installed, every round also times LAMMPS on its own spinning bed
(``bench_peers.py``'s inputs and cached state) and the table gives the ratio of the same
round; ``granflow bench peers`` runs all the engines side by side.

Memory: peak resident memory of constructing and stepping the reference's full scene
(65 863 beads, 450 mm drum), in a subprocess (``--memory``).

``measure(threads, n_steps)`` is the entry point the peers benchmark calls.

Usage::

    granflow bench dem [--steps 2000] [--threads 1 2] [--repeats 3] [--no-accuracy] [--memory]
                       [--output-every 1000] [--output-steps 10000] [--lammps auto|yes|no]
"""

from __future__ import annotations

import argparse
import pathlib
import subprocess
import sys
import time
import warnings

import numpy as np

RESULTS = pathlib.Path(__file__).resolve().parent / "results"
STATE = RESULTS / "dem_flowing_state.npz"
DT = 1.23e-6
SETTLE_TIME = 0.6  # s simulated from the initial grid to a flowing bed (settle + spin up)


def _scene():
    import granflow as gf

    return gf.Scene.drum(
        rpm=35, drum_diameter=0.15, drum_length=0.024, bead_diameter=0.003, fill=0.4, seed=0
    )


def flowing_scene(verbose: bool = True):
    """The scaled drum in a flowing state (made once, then read from the cache)."""
    import granflow as gf

    scene = _scene()
    if STATE.is_file():
        data = np.load(STATE)
        if data["x"].shape[0] == scene.n_beads:
            return scene.replace(
                positions=data["x"], velocities=data["v"], angular_velocities=data["w"]
            )
    if verbose:
        print(
            f"making the flowing state ({SETTLE_TIME} s simulated, cached in {STATE}) ...",
            flush=True,
        )
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # settle at tc/25 (accuracy does not matter here), then the benchmark's dt takes over
        e = gf.dem.Engine(scene, dt=4e-6, threads=1)
    e.step(int(SETTLE_TIME / e.dt))
    RESULTS.mkdir(parents=True, exist_ok=True)
    np.savez(STATE, x=e.wrapped_positions(), v=e.v, w=e.w)
    if verbose:
        print(f"  done in {time.perf_counter() - t0:.0f} s", flush=True)
    return scene.replace(positions=e.wrapped_positions(), velocities=e.v, angular_velocities=e.w)


_ENGINE_CACHE: dict = {}


def _resort_default() -> dict:
    """``resort=True`` where the engine has it (simulate re-sorts the beads at rebuilds)."""
    import inspect

    import granflow as gf

    return {"resort": True} if "resort" in inspect.signature(gf.dem.Engine).parameters else {}


_RESORT = _resort_default()


def measure(threads: int, n_steps: int) -> float:
    """Particle-steps per second (wall clock); see :func:`measure_both`."""
    return measure_both(threads, n_steps)[0]


def measure_both(threads: int, n_steps: int) -> tuple[float, float]:
    """Particle-steps per second of ``n_steps`` steps of the flowing scaled drum.

    Full physics (friction, history, rotating drum), dt = 1.23e-6 s, the given number of
    numba threads, neighbour-list rebuilds included, no output, beads in cell order and
    re-sorted at the rebuilds as :func:`granflow.simulate` steps them. A fresh engine from the cached flowing state each
    call (so calls are comparable), after a 100-step warm-up.
    Returns (wall-clock rate, rate per CPU-second of this process).
    """
    import granflow as gf
    from granflow.dem._simulate import _permuted, cell_order

    scene = _ENGINE_CACHE.get("sorted")
    if scene is None:  # beads in cell order, as simulate() steps them
        flowing = _ENGINE_CACHE.get("scene") or flowing_scene()
        scene = _ENGINE_CACHE["sorted"] = _permuted(flowing, cell_order(flowing))
    e = gf.dem.Engine(scene, dt=DT, threads=int(threads), **_RESORT)
    e.step(100)
    t0 = time.perf_counter()
    c0 = time.process_time()
    e.step(int(n_steps))
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    # per CPU-second: with one thread, the speed the code would have on an idle core
    return e.n * int(n_steps) / wall, e.n * int(n_steps) / cpu


def measure_output(threads: int, n_steps: int, snapshot_every: int = 1000) -> float:
    """Particle-steps per second of :func:`granflow.simulate` writing its H5MD trajectory.

    The whole call, end to end: the cell sort, the initial force evaluation, a frame
    (positions, velocities, forces, spins, contact lists, observables) and a checkpoint
    every ``snapshot_every`` steps (10x the default frequency at 1000), to a temporary
    file, from the flowing scaled drum at dt = 1.23e-6 s.
    """
    import tempfile

    import granflow as gf

    flowing = _ENGINE_CACHE.get("scene") or flowing_scene()
    _ENGINE_CACHE["scene"] = flowing
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        gf.simulate(
            flowing,
            pathlib.Path(tmp) / "run.h5",
            duration=n_steps * DT,
            dt=DT,
            snapshot_every=snapshot_every,
            progress=False,
            threads=int(threads),
        )
        wall = time.perf_counter() - t0
    return flowing.n_beads * n_steps / wall


def _lammps(choice: str):
    """The LAMMPS peer of ``bench_peers.py`` (its cached spinning bed), or None (with why)."""
    import importlib.util
    import shutil

    exe = shutil.which("lmp") or shutil.which("lmp_serial")
    if choice == "no":
        return None, "LAMMPS not run (--lammps no)"
    if exe is None:
        if choice == "yes":
            raise SystemExit("--lammps yes: no lmp on PATH (apt-get install -y lammps)")
        return (
            None,
            "LAMMPS not installed (apt-get install -y lammps): ratios from docs/benchmarks/peers.rst",
        )
    path = pathlib.Path(__file__).resolve().parent / "bench_peers.py"
    spec = importlib.util.spec_from_file_location("granflow_bench_peers", path)
    peers = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(peers)
    return peers.Lammps(exe, False, 40000, 40000), None


def _profile(n_steps: int) -> dict:
    """Time per kernel of a step (1 thread) and the contact counts of the flowing state.

    ``pairs``: the pair kernel as a run calls it (per-contact forces not stored);
    ``finish``: the chunk spills, drum and walls, the kick and the next step's drift (one
    call in a run); ``split``: one split of the near list (a run splits every ~30 steps).
    """
    import granflow as gf
    from granflow.dem._simulate import _permuted, cell_order

    scene = _ENGINE_CACHE.get("sorted")
    if scene is None:  # beads in cell order, as simulate() steps them (and measure() times)
        flowing = _ENGINE_CACHE.get("scene") or flowing_scene()
        scene = _ENGINE_CACHE["sorted"] = _permuted(flowing, cell_order(flowing))
    e = gf.dem.Engine(scene, dt=DT, threads=1)
    e.step(50)
    import numba

    old = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        t = {}
        t0 = time.perf_counter()
        for _ in range(n_steps):  # (the near list of the state stepped to: still valid)
            e._pairs(store=False, split=False)
        t["pairs"] = (time.perf_counter() - t0) / n_steps
        t0 = time.perf_counter()
        for _ in range(n_steps):
            e._split()
        t["split"] = (time.perf_counter() - t0) / n_steps
        t0 = time.perf_counter()
        for s in range(n_steps):  # finish needs the pair kernel's sums of the same step
            # (split every 16 steps, as often as a run does at most on this drum)
            e._pairs(store=False, split=s % 16 == 0)
            e._finish(kick=True, drift_next=True)
        t["finish"] = (time.perf_counter() - t0) / n_steps - t["pairs"] - t["split"] / 16
        t0 = time.perf_counter()
        for _ in range(5):
            e._rebuild()
        t["rebuild"] = (time.perf_counter() - t0) / 5
    finally:
        numba.set_num_threads(old)
    t["contacts"] = int(np.count_nonzero(e.touch == 1))
    t["list"] = int(e.nbr.size)
    t["wall"] = int(np.count_nonzero(e.drum_touch == 1))
    return t


def accuracy_table(ratios=(10, 20, 50, 100)) -> list[tuple]:
    """(contact, law, tc/dt, e, e error, tc error) rows of the two-body collisions."""
    import granflow as gf

    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "tests" / "dem"))
    from dem_helpers import GLASS0, STEEL0, drum_collision, pair_collision, wall_collision

    rows = []
    cases = [
        ("bead-bead", pair_collision, GLASS0),
        ("bead-wall", wall_collision, STEEL0),
        ("bead-drum", drum_collision, STEEL0),
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", gf.dem.TimeStepWarning)
        for name, fn, mat in cases:
            for law, nt in (("linear", False), ("no-tension", True)):
                for r in ratios:
                    e, tc = fn(no_tension=nt, dt=mat.contact_duration / r)
                    rows.append(
                        (
                            name,
                            law,
                            r,
                            e,
                            e / mat.restitution_normal - 1,
                            tc / mat.contact_duration - 1,
                        )
                    )
    return rows


def memory_full_scene() -> float:
    """Peak resident memory [MB] of building and stepping the 65 863-bead reference scene."""
    code = (
        "import resource, granflow as gf\n"
        "s = gf.Scene.drum(drum_diameter=0.45)\n"
        "e = gf.dem.Engine(s, dt=1.23e-6)\n"
        "e.step(20)\n"
        "print(s.n_beads, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    n, mb = out.stdout.split()
    return int(n), float(mb)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="granflow bench dem",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--steps", type=int, default=2000, help="timed steps per measurement")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeats", type=int, default=3, help="alternating rounds")
    parser.add_argument("--no-accuracy", action="store_true")
    parser.add_argument("--no-profile", action="store_true")
    parser.add_argument(
        "--lammps",
        choices=("auto", "yes", "no"),
        default="auto",
        help="time LAMMPS in every round too (auto: where lmp is installed)",
    )
    parser.add_argument("--lammps-steps", type=int, default=5000, help="timed LAMMPS steps")
    parser.add_argument(
        "--output-every",
        type=int,
        default=1000,
        help="also time simulate() writing a frame every N steps (0: skip)",
    )
    parser.add_argument(
        "--output-steps", type=int, default=10_000, help="steps of each run with output"
    )
    parser.add_argument("--memory", action="store_true", help="also the full reference scene")
    args = parser.parse_args(argv)

    import os

    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    scene = _ENGINE_CACHE["scene"] = flowing_scene()
    from granflow.dem._simulate import chunk_count

    print(
        f"scaled drum: {scene.n_beads} beads ({chunk_count(scene.n_beads)} work chunks: "
        f"the same bits at any thread count), dt = {DT} s, load average {load:.1f} "
        f"on {os.cpu_count()} cores"
    )
    lammps, why_not = _lammps(args.lammps)
    measure(1, 50)  # compile
    rates: dict[int, list[float]] = {t: [] for t in args.threads}
    cpu_rates: dict[int, list[float]] = {t: [] for t in args.threads}
    vs_lammps: dict[int, list[float]] = {t: [] for t in args.threads}
    lmp_rates = []
    for _ in range(args.repeats):  # alternate, so that load changes hit all settings alike
        if lammps is not None:
            lmp_rates.append(lammps.speed(args.lammps_steps)["rate"])
        for t in args.threads:
            wall, cpu = measure_both(t, args.steps)
            rates[t].append(wall)
            cpu_rates[t].append(cpu)
            if lmp_rates:
                vs_lammps[t].append(wall / lmp_rates[-1])
    base = np.median(rates[args.threads[0]])
    print(
        "\nthreads | particle-steps/s wall (median) | range | vs first | per CPU-second"
        " | x LAMMPS (same round, median)"
    )
    for t in args.threads:
        r = np.array(rates[t])
        ratio = f"{np.median(vs_lammps[t]):.2f}x" if vs_lammps[t] else "-"
        print(
            f"{t:7d} | {np.median(r):.3g} | {r.min():.3g} - {r.max():.3g} | "
            f"{np.median(r) / base:.2f}x | {np.median(cpu_rates[t]):.3g} | {ratio}"
        )
    if lmp_rates:
        print(
            f"(LAMMPS {lammps.version}, one rank, its own spinning bed of the same recipe: "
            f"{np.median(lmp_rates):.3g} particle-steps/s, {min(lmp_rates):.3g} - "
            f"{max(lmp_rates):.3g}; all engines side by side: granflow bench peers)"
        )
    else:
        print(f"({why_not})")

    if args.output_every:
        out = {t: [] for t in args.threads}
        for _ in range(args.repeats):
            for t in args.threads:
                out[t].append(measure_output(t, args.output_steps, args.output_every))
        print(
            f"\nwith output (granflow.simulate end to end, {args.output_steps} steps, a frame "
            f"with contacts and a checkpoint every {args.output_every} steps)"
        )
        for t in args.threads:
            r = np.array(out[t])
            print(
                f"{t:7d} | {np.median(r):.3g} | {r.min():.3g} - {r.max():.3g} | "
                f"{np.median(r) / np.median(rates[t]):.2f}x of no output"
            )

    if not args.no_profile:
        p = _profile(200)
        step = p["pairs"] + p["finish"]
        print(
            f"\nprofile (1 thread): {p['contacts']} bead contacts, {p['wall']} drum contacts, "
            f"{p['list']} list entries"
        )
        for k in ("pairs", "finish"):
            print(f"  {k:7s} {p[k] * 1e6:8.1f} us/step  ({p[k] / step:.0%})")
        print(
            f"  rebuild {p['rebuild'] * 1e6:8.1f} us each; near-list split "
            f"{p['split'] * 1e6:.1f} us each; pairs per list entry "
            f"{p['pairs'] / p['list'] * 1e9:.1f} ns"
        )

    if not args.no_accuracy:
        print("\ncontact | law | tc/dt | e | e error | tc error")
        for name, law, r, e, de, dtc in accuracy_table():
            print(f"{name} | {law} | {r} | {e:.4f} | {de:+.2%} | {dtc:+.2%}")

    if args.memory:
        n, mb = memory_full_scene()
        print(f"\nfull reference scene: {n} beads, peak resident memory {mb:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
