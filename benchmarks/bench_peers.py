"""granflow beside LAMMPS and YADE on the same scaled drum: speed, and the accuracy they miss.

``granflow bench peers [options]`` (or ``python benchmarks/bench_peers.py``).

Speed: the scaled drum of the reference study (drum radius 75 mm, 3 mm beads, period 24 mm,
~7300 beads, 35 rpm, dt = 1.23e-6 s), particle-steps per second of

* LAMMPS (Debian ``lmp``, one MPI rank): ``N x nbench / Loop time`` of ``in.drum.bench``;
* YADE (Debian ``yade``, ``-j1`` and ``-j2``): ``drum_bench.py``'s figure;
* granflow (1 and 2 threads): ``measure(threads, n_steps)`` of ``benchmarks/bench_dem.py``
  (granflow's own flowing bed), and ``granflow*``: the same engine stepping LAMMPS's
  spinning bed read from its data file (the same 7308 beads, positions and velocities, so
  the contact network is the one LAMMPS is timed on; ``--no-same-bed`` skips it);
* ``granflow*sim``: :func:`granflow.simulate` on that bed, end to end with its default
  output (a frame every 10 000 steps), ``--simulate-steps`` steps a run (issue 13's row:
  20 000; off by default);
* ``granflow+h5md``: :func:`granflow.simulate` end to end with its output switched on, a
  frame (with the contact lists) and a checkpoint every ``--output-every`` steps
  (``measure_output`` of ``bench_dem.py``; LAMMPS's timed run writes no dump).

They run in alternating rounds in one invocation, so a neighbour's load hits all of them
alike; ratios are taken round by round and the median is reported. The peers' settled,
spinning states are prepared once (a few minutes of one core) and cached under
``benchmarks/results/peers/`` (git-ignored); ``--fresh`` rebuilds them.

Accuracy: a head-on two-body collision (no gravity, no friction effect) with the drum's
materials, bead-bead (en = 0.56) and bead-wall (en = 0.46), tc = 1e-4 s, at dt = 1.23e-6 s
(and granflow's default dt), the initial gap shifted over ``--phases`` fractions of one
step. Realised restitution ``e = -v_out / v_in`` (relative normal velocity) and contact
duration (zero crossings of the geometric overlap, linearly interpolated between steps)
against the requested en and tc. LAMMPS: ``peers/lammps/in.collision`` (pair gran/hooke/history
and fix wall/gran with the drum's constants); YADE: ``peers/yade/collision.py``
(ViscElMat, facet wall); granflow: :func:`granflow.simulate` on a two-bead scene, a bead
and a flat :class:`granflow.Wall`, and a bead moving radially onto the (still) drum of the
scaled scene, in both normal-force modes.

A peer that is not installed is skipped with a note (``apt-get install -y lammps yade``).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import pathlib
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent
PEERS = HERE / "peers"
RESULTS = HERE / "results" / "peers"

TC = 1e-4
DT_BENCH = 1.23e-6
RADIUS = 1.5e-3
DENSITY = 2500.0
EN_BB, EN_BW, ET = 0.56, 0.46, 0.46
MU_BB, MU_BW = 0.5, 0.95
V_IN = 1.0  # relative normal approach speed [m s-1]
DRUM_R = 0.075  # drum radius of the scaled scene [m]
GAP0 = 2e-6  # initial surface gap [m]

LAMMPS_FILES = (
    "in.drum.bench",
    "in.drum.common",
    "in.drum.setup",
    "in.drum.spin",
    "in.collision",
    "params.py",
)
YADE_FILES = ("collision.py", "drum_bench.py", "drum_common.py", "drum_settle.py", "drum_spin.py")


# ------------------------------------------------------------------------- helpers
def _log(msg: str) -> None:
    print(msg, flush=True)


def _run(cmd, cwd, env=None, timeout=3600) -> subprocess.CompletedProcess:
    full_env = dict(os.environ, **(env or {}))
    proc = subprocess.run(
        cmd, cwd=cwd, env=full_env, capture_output=True, text=True, timeout=timeout
    )
    if proc.returncode != 0:
        tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-15:])
        raise RuntimeError(
            f"{' '.join(map(str, cmd))} failed in {cwd} (exit {proc.returncode}):\n{tail}"
        )
    return proc


def _workdir(name: str, files) -> pathlib.Path:
    work = RESULTS / name
    work.mkdir(parents=True, exist_ok=True)
    for f in files:
        src = PEERS / name / f
        dst = work / f
        if not dst.exists() or dst.read_bytes() != src.read_bytes():
            shutil.copyfile(src, dst)
    return work


def _machine_busy() -> float:
    """Busy CPU seconds of the whole machine so far (/proc/stat), NaN where unavailable."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
    except OSError:
        return math.nan
    return (sum(v) - v[3] - v[4]) / os.sysconf("SC_CLK_TCK")


def _own_cpu() -> float:
    import resource

    me, kids = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _timed(fn, *a) -> dict:
    """Run a timing and record how many cores other processes kept busy meanwhile."""
    m0, c0, t0 = _machine_busy(), _own_cpu(), time.perf_counter()
    row = fn(*a)
    m1, c1, t1 = _machine_busy(), _own_cpu(), time.perf_counter()
    row["others_cores"] = max(0.0, (m1 - m0) - (c1 - c0)) / (t1 - t0)
    return row


def _timed_row(engine: str, threads: int, n_beads: int, steps: int, wall: float) -> dict:
    """A speed row of ``steps`` steps of ``n_beads`` beads that took ``wall`` seconds."""
    return dict(
        engine=engine,
        threads=threads,
        n_beads=n_beads,
        steps=steps,
        wall_s=wall,
        rate=n_beads * steps / wall,
    )


def _median(xs):
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    return statistics.median(xs) if xs else math.nan


def _crossings(t, overlap):
    """Interpolated times where the overlap turns positive, then back to <= 0."""
    t_on = t_off = None
    for k in range(1, len(t)):
        a, b = overlap[k - 1], overlap[k]
        if t_on is None and a <= 0 < b:
            t_on = t[k - 1] + (t[k] - t[k - 1]) * (0 - a) / (b - a)
        elif t_on is not None and a > 0 >= b:
            t_off = t[k - 1] + (t[k] - t[k - 1]) * a / (a - b)
            break
    return None if t_on is None or t_off is None else t_off - t_on


# ------------------------------------------------------------------------- LAMMPS
def read_lammps_data(path: pathlib.Path):
    """Positions [m], radii [m], velocities [m s-1], angular velocities [rad s-1] of a
    LAMMPS ``atom_style sphere`` data file (``write_data``), ordered by atom id."""
    import numpy as np

    lines = pathlib.Path(path).read_text().splitlines()

    def section(name):
        start = next((k for k, line in enumerate(lines) if line.strip().startswith(name)), None)
        if start is None:
            raise ValueError(f"{path}: no '{name}' section (not a LAMMPS sphere data file)")
        rows = []
        for line in lines[start + 1 :]:
            if not line.strip():
                if rows:
                    break
                continue
            rows.append([float(v) for v in line.split()[:7]])
        return np.array(rows)

    atoms, vel = section("Atoms"), section("Velocities")
    atoms, vel = atoms[np.argsort(atoms[:, 0])], vel[np.argsort(vel[:, 0])]
    # Atoms (sphere): id type diameter density x y z; Velocities: id vx vy vz wx wy wz
    return atoms[:, 4:7], atoms[:, 2] / 2, vel[:, 1:4], vel[:, 4:7]


class Lammps:
    name = "LAMMPS"

    def __init__(self, exe: str, fresh: bool, nsettle: int, nspin: int):
        self.exe = exe
        self.work = _workdir("lammps", LAMMPS_FILES)
        self.nsettle, self.nspin = nsettle, nspin
        self.version = self._version()
        stamp = self.work / "prepared.json"
        want = {"nsettle": nsettle, "nspin": nspin, "dtspin": 5e-6}
        if (
            fresh
            or not (self.work / "data.drum.spun").is_file()
            or not stamp.is_file()
            or json.loads(stamp.read_text()) != want
        ):
            self._prepare()
            stamp.write_text(json.dumps(want))

    def _version(self) -> str:
        out = subprocess.run([self.exe, "-h"], capture_output=True, text=True).stdout
        m = re.search(r"Large-scale Atomic/Molecular Massively Parallel Simulator - (.+)", out)
        return m.group(1).strip() if m else "?"

    def _prepare(self) -> None:
        t0 = time.perf_counter()
        _log(
            f"  LAMMPS: preparing the settled, spinning drum in {self.work} "
            f"({self.nsettle} settle + {self.nspin} spin steps at 5e-6 s) ..."
        )
        _run([sys.executable, "params.py"], self.work)
        _run(
            [
                self.exe,
                "-nocite",
                "-in",
                "in.drum.setup",
                "-var",
                "nsettle",
                str(self.nsettle),
                "-log",
                "log.setup",
            ],
            self.work,
        )
        _run(
            [
                self.exe,
                "-nocite",
                "-in",
                "in.drum.spin",
                "-var",
                "nspin",
                str(self.nspin),
                "-var",
                "dtspin",
                "5e-6",
                "-var",
                "datain",
                "data.drum.settled",
                "-var",
                "dataout",
                "data.drum.spun",
                "-log",
                "log.spin",
            ],
            self.work,
        )
        _log(f"  LAMMPS: prepared in {time.perf_counter() - t0:.0f} s")

    def speed(self, steps: int) -> dict:
        proc = _run(
            [
                self.exe,
                "-nocite",
                "-in",
                "in.drum.bench",
                "-var",
                "datain",
                "data.drum.spun",
                "-var",
                "nwarm",
                "500",
                "-var",
                "nbench",
                str(steps),
                "-log",
                "log.bench",
            ],
            self.work,
        )
        loops = re.findall(
            r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms",
            proc.stdout,
        )
        if len(loops) < 2:
            raise RuntimeError(
                f"LAMMPS bench printed no second 'Loop time' line:\n{proc.stdout[-800:]}"
            )
        loop, _, nsteps, natoms = loops[-1]
        return dict(
            engine=self.name,
            threads=1,
            n_beads=int(natoms),
            steps=int(nsteps),
            wall_s=float(loop),
            rate=int(natoms) * int(nsteps) / float(loop),
        )

    def collision(self, kind: str, dt: float, phase: float) -> dict:
        gap = GAP0 + phase * V_IN * dt
        nsteps = int((gap / V_IN + 2.2 * TC) / dt) + 20
        with tempfile.TemporaryDirectory(dir=self.work) as tmp:
            tmp = pathlib.Path(tmp)
            for f in ("in.collision", "in.params.lmp"):
                shutil.copyfile(self.work / f, tmp / f)
            _run(
                [
                    self.exe,
                    "-nocite",
                    "-in",
                    "in.collision",
                    "-var",
                    "kind",
                    "pair" if kind == "bead-bead" else "wall",
                    "-var",
                    "dt",
                    repr(dt),
                    "-var",
                    "gap",
                    repr(gap),
                    "-var",
                    "nsteps",
                    str(nsteps),
                    "-log",
                    "none",
                ],
                tmp,
            )
            rows = [
                list(map(float, line.split()))
                for line in (tmp / "coll.txt").read_text().splitlines()
                if line and not line.startswith("#")
            ]
        t = [r[0] for r in rows]
        if kind == "bead-bead":
            overlap = [2 * RADIUS - (r[2] - r[1]) for r in rows]
            v_in, v_out = rows[0][4] - rows[0][3], rows[-1][4] - rows[-1][3]
        else:
            overlap = [RADIUS - r[1] for r in rows]
            v_in, v_out = rows[0][3], rows[-1][3]
        return dict(e=-v_out / v_in, tc=_crossings(t, overlap))


# --------------------------------------------------------------------------- YADE
class Yade:
    name = "YADE"

    def __init__(self, exe: str, fresh: bool, tsettle: float, tspin: float):
        self.exe = exe
        self.work = _workdir("yade", YADE_FILES)
        self.version = self._version()
        stamp = self.work / "prepared.json"
        want = {"tsettle": tsettle, "tspin": tspin, "dt": 1e-5}
        if (
            fresh
            or not (self.work / "drum_settled.bin.gz").is_file()
            or not stamp.is_file()
            or json.loads(stamp.read_text()) != want
        ):
            t0 = time.perf_counter()
            _log(
                f"  YADE: preparing the settled, spinning drum in {self.work} "
                f"({tsettle} s settle + {tspin} s spin at dt 1e-5 s) ..."
            )
            _run(
                [self.exe, "-n", "-j1", "-x", "drum_settle.py"],
                self.work,
                env={"GF_TSETTLE": str(tsettle), "GF_TSPIN": "0", "GF_OUT": str(self.work)},
            )
            _run(
                [self.exe, "-n", "-j1", "-x", "drum_spin.py"],
                self.work,
                env={"GF_TSPIN": str(tspin)},
            )
            stamp.write_text(json.dumps(want))
            _log(f"  YADE: prepared in {time.perf_counter() - t0:.0f} s")

    def _version(self) -> str:
        out = subprocess.run([self.exe, "--version"], capture_output=True, text=True)
        m = re.search(r"Yade version: (\S+)", out.stdout + out.stderr)
        return m.group(1) if m else "?"

    def speed(self, steps: int, threads: int) -> dict:
        proc = _run(
            [self.exe, "-n", f"-j{threads}", "-x", "drum_bench.py"],
            self.work,
            env={"GF_DT": repr(DT_BENCH), "GF_STEPS": str(steps), "GF_WARM": "200"},
        )
        line = [l for l in proc.stdout.splitlines() if l.startswith("RESULT ")]
        if not line:
            raise RuntimeError(f"YADE bench printed no RESULT line:\n{proc.stdout[-800:]}")
        r = json.loads(line[-1][len("RESULT ") :])
        return dict(
            engine=self.name,
            threads=threads,
            n_beads=r["N"],
            steps=r["steps"],
            wall_s=r["wall_s"],
            rate=r["pstep_per_s"],
        )

    def collisions(self, dts, phases: int) -> dict:
        """{(kind, dt): [dict(e, tc), ...]} from collision.py."""
        divs = ",".join(repr(TC / dt) for dt in dts)
        _run(
            [self.exe, "-n", "-j1", "-x", "collision.py"],
            self.work,
            env={"GF_DIVS": divs, "GF_NPHASE": str(phases), "GF_OUT": str(self.work)},
        )
        data = json.loads((self.work / "collision_results.json").read_text())
        out: dict = {}
        for r in data["results"]:
            kind = "bead-bead" if r["kind"] == "sphere-sphere" else "bead-wall"
            dt = min(dts, key=lambda d: abs(d - r["dt"]))
            out.setdefault((kind, dt), []).append(dict(e=r["e_measured"], tc=r["contact_duration"]))
        return out


# ------------------------------------------------------------------------ granflow
def lammps_bed_scene(data_file: pathlib.Path):
    """LAMMPS's spinning bed (its data file) as a granflow Scene in the scaled drum."""
    import granflow as gf

    x, r, v, w = read_lammps_data(data_file)
    return gf.Scene(x, r, v, w, period=0.024, drum=gf.Drum(diameter=0.15, rpm=35.0))


class Granflow:
    name = "granflow"

    def __init__(self):
        import granflow

        self.version = granflow.__version__
        self._measure = None
        self._module = None
        self._lammps_scene: dict = {}
        path = HERE / "bench_dem.py"
        if path.is_file():
            spec = importlib.util.spec_from_file_location("granflow_bench_dem", path)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            self._module = module
            self._measure = getattr(module, "measure", None)

    @property
    def can_time(self) -> bool:
        return self._measure is not None

    def speed(self, steps: int, threads: int) -> dict:
        r = self._measure(threads, steps)
        if isinstance(r, dict):
            rate = next(v for k, v in r.items() if "particle_steps" in k or k == "rate")
            n = r.get("n_beads", r.get("n", math.nan))
            wall = r.get("wall_s", r.get("seconds", math.nan))
        else:
            rate = float(r)
            cache = getattr(self._module, "_ENGINE_CACHE", {})
            scene = cache.get("sorted") or cache.get("scene")
            n = scene.n_beads if scene is not None else math.nan
            wall = n * steps / rate
        return dict(
            engine=self.name, threads=threads, n_beads=n, steps=steps, wall_s=wall, rate=float(rate)
        )

    def speed_output(self, steps: int, threads: int, every: int) -> dict:
        """``granflow.simulate`` end to end, writing a frame and a checkpoint every ``every`` steps."""
        rate = self._module.measure_output(threads, steps, every)
        scene = getattr(self._module, "_ENGINE_CACHE", {}).get("scene")
        n = scene.n_beads if scene is not None else math.nan
        return dict(
            engine="granflow+h5md",
            threads=threads,
            n_beads=n,
            steps=steps,
            wall_s=n * steps / rate,
            rate=float(rate),
        )

    def speed_same_bed(self, data_file: pathlib.Path, steps: int, threads: int) -> dict:
        """granflow stepping LAMMPS's own spinning bed (same 7308 beads, positions, velocities)."""
        import granflow as gf

        scene = self._lammps_scene.get(data_file)
        if scene is None:
            scene = lammps_bed_scene(data_file)
            try:  # beads in cell order, as simulate() steps them (and measure() times them)
                from granflow.dem._simulate import _permuted, cell_order

                scene = _permuted(scene, cell_order(scene))
            except ImportError:
                pass
            self._lammps_scene[data_file] = scene
        import inspect  # (re-sorted at rebuilds, as simulate steps them, where it can)

        resort = "resort" in inspect.signature(gf.dem.Engine).parameters
        e = gf.dem.Engine(
            scene, dt=DT_BENCH, threads=int(threads), **({"resort": True} if resort else {})
        )
        e.step(100)
        t0 = time.perf_counter()
        e.step(int(steps))
        wall = time.perf_counter() - t0
        return _timed_row("granflow*", threads, e.n, steps, wall)

    def simulate_same_bed(self, data_file: pathlib.Path, steps: int, threads: int) -> dict:
        """``granflow.simulate`` on LAMMPS's own spinning bed, end to end (issue 13's row):
        the cell sort, the engine's start, the writer, the frames and checkpoints of the
        default output (a frame every 10 000 steps) and the close, into a temporary file."""
        import tempfile
        import warnings

        import granflow as gf

        scene = lammps_bed_scene(data_file)
        with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            gf.simulate(
                scene,
                pathlib.Path(tmp) / "run.h5",
                duration=steps * DT_BENCH,
                dt=DT_BENCH,
                threads=int(threads),
                progress=False,
            )
            wall = time.perf_counter() - t0
        return _timed_row("granflow*sim", threads, scene.n_beads, steps, wall)

    def collision(self, kind: str, dt: float | None, phase: float, no_tension: bool) -> dict:
        import h5py
        import numpy as np

        import granflow as gf

        glass = gf.Material(
            density=DENSITY,
            friction=MU_BB,
            restitution_normal=EN_BB,
            restitution_tangential=ET,
            contact_duration=TC,
        )
        steel = gf.Material(
            density=7800,
            friction=MU_BW,
            restitution_normal=EN_BW,
            restitution_tangential=ET,
            contact_duration=TC,
        )
        step = (
            dt
            if dt is not None
            else gf.dem.default_dt(gf.Scene([[0, 0, 0]], RADIUS, material=glass, gravity=(0, 0, 0)))
        )
        gap = GAP0 + phase * V_IN * step
        if kind == "bead-bead":
            scene = gf.Scene(
                [[0, 0, 0], [2 * RADIUS + gap, 0, 0]],
                RADIUS,
                velocities=[[V_IN / 2, 0, 0], [-V_IN / 2, 0, 0]],
                material=glass,
                gravity=(0, 0, 0),
                no_tension=no_tension,
            )
        elif kind == "bead-wall":
            wall = gf.Wall(point=(0, 0, 0), normal=(1, 0, 0), material=steel)
            scene = gf.Scene(
                [[RADIUS + gap, 0, 0]],
                RADIUS,
                velocities=[[-V_IN, 0, 0]],
                material=glass,
                gravity=(0, 0, 0),
                walls=(wall,),
                no_tension=no_tension,
            )
        else:  # bead-drum: radially onto the (still) drum of the scaled scene, D = 0.15 m
            drum = gf.Drum(diameter=2 * DRUM_R, rpm=0.0, material=steel)
            scene = gf.Scene(
                [[DRUM_R - RADIUS - gap, 0.012, 0]],
                RADIUS,
                velocities=[[V_IN, 0, 0]],
                material=glass,
                gravity=(0, 0, 0),
                period=0.024,
                drum=drum,
                no_tension=no_tension,
            )
        with tempfile.TemporaryDirectory() as tmp:
            path = pathlib.Path(tmp) / "collision.h5"
            # one thread: two beads do not pay for numba's parallel launch
            gf.simulate(
                scene,
                path,
                duration=gap / V_IN + 2.2 * TC,
                dt=dt,
                snapshot_every=1,
                progress=False,
                threads=1,
            )
            with h5py.File(path) as f:
                t = f["particles/beads/position/time"][()]
                x = f["particles/beads/position/value"][:, :, 0]
                v = f["particles/beads/velocity/value"][:, :, 0]
        if kind == "bead-bead":
            overlap = 2 * RADIUS - (x[:, 1] - x[:, 0])
            v_in, v_out = v[0, 1] - v[0, 0], v[-1, 1] - v[-1, 0]
        elif kind == "bead-wall":
            overlap = RADIUS - x[:, 0]
            v_in, v_out = v[0, 0], v[-1, 0]
        else:
            overlap = x[:, 0] + RADIUS - DRUM_R
            v_in, v_out = -v[0, 0], -v[-1, 0]
        return dict(
            e=float(-v_out / v_in), tc=_crossings(list(t), list(np.asarray(overlap))), dt=step
        )


# ---------------------------------------------------------------------------- main
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="granflow bench peers", description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=2, help="alternating timing rounds (default 2)")
    p.add_argument(
        "--lammps-steps", type=int, default=5000, help="timed LAMMPS steps (default 5000)"
    )
    p.add_argument("--yade-steps", type=int, default=1000, help="timed YADE steps (default 1000)")
    p.add_argument(
        "--granflow-steps", type=int, default=2000, help="timed granflow steps (default 2000)"
    )
    p.add_argument(
        "--threads", default="1,2", help="thread counts for YADE and granflow (default 1,2)"
    )
    p.add_argument("--peers", default="lammps,yade", help="peers to run (default lammps,yade)")
    p.add_argument("--phases", type=int, default=4, help="contact phases per collision (default 4)")
    p.add_argument(
        "--output-every",
        type=int,
        default=1000,
        help="also time granflow.simulate() writing a frame with contacts and a "
        "checkpoint every N steps (granflow+h5md; 0: skip; default 1000, 10x "
        "the default frame rate)",
    )
    p.add_argument(
        "--output-steps",
        type=int,
        default=10_000,
        help="steps of each granflow+h5md run (default 10000)",
    )
    p.add_argument("--no-speed", action="store_true", help="skip the timings")
    p.add_argument("--no-accuracy", action="store_true", help="skip the two-body collisions")
    p.add_argument(
        "--simulate-steps",
        type=int,
        default=0,
        help="also time granflow.simulate() end to end on LAMMPS's bed for this many steps "
        "(granflow*sim; the issue-13 row uses 20000; default 0: skip)",
    )
    p.add_argument(
        "--no-same-bed",
        action="store_true",
        help="do not also time granflow on LAMMPS's own spinning bed (granflow*)",
    )
    p.add_argument("--fresh", action="store_true", help="rebuild the peers' cached drum states")
    p.add_argument("--lammps-settle", type=int, default=40000, help="LAMMPS settle steps (5e-6 s)")
    p.add_argument("--lammps-spin", type=int, default=40000, help="LAMMPS spin-up steps (5e-6 s)")
    p.add_argument("--yade-settle", type=float, default=0.15, help="YADE settle time [s]")
    p.add_argument("--yade-spin", type=float, default=0.1, help="YADE spin-up time [s]")
    p.add_argument(
        "--json",
        type=pathlib.Path,
        default=RESULTS / "peers.json",
        help="where to write the figures (default benchmarks/results/peers/peers.json)",
    )
    return p


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    threads = [int(t) for t in args.threads.split(",") if t]
    wanted = {p.strip().lower() for p in args.peers.split(",") if p.strip()}
    RESULTS.mkdir(parents=True, exist_ok=True)
    notes: list[str] = []
    engines: dict = {}
    lmp = shutil.which("lmp") or shutil.which("lmp_serial")
    yade = shutil.which("yade")
    if "lammps" in wanted:
        if lmp:
            engines["lammps"] = Lammps(lmp, args.fresh, args.lammps_settle, args.lammps_spin)
        else:
            notes.append("LAMMPS not installed (apt-get install -y lammps): skipped")
    if "yade" in wanted:
        if yade:
            engines["yade"] = Yade(yade, args.fresh, args.yade_settle, args.yade_spin)
        else:
            notes.append("YADE not installed (apt-get install -y yade): skipped")
    gfw = Granflow()
    for n in notes:
        _log(f"note: {n}")
    report: dict = {
        "machine": {"cpus": os.cpu_count(), "load_before": os.getloadavg()},
        "versions": {k: e.version for k, e in engines.items()} | {"granflow": gfw.version},
        "notes": notes,
    }

    if not args.no_speed:
        report["speed"] = _speed(args, engines, gfw, threads, notes)
    if not args.no_accuracy:
        report["accuracy"] = _accuracy(args, engines, gfw)
    report["machine"]["load_after"] = os.getloadavg()
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=1, default=str))
    _log(f"\nfigures written to {args.json}")
    return 0


def _speed(args, engines, gfw, threads, notes) -> dict:
    if not gfw.can_time:
        notes.append("benchmarks/bench_dem.py has no measure(threads, n_steps): granflow not timed")
        _log("note: " + notes[-1])
    runs = []
    for rnd in range(args.rounds):
        _log(f"round {rnd + 1}/{args.rounds}")
        if "lammps" in engines:
            runs.append(dict(_timed(engines["lammps"].speed, args.lammps_steps), round=rnd))
            _log(
                f"  LAMMPS 1 rank        {runs[-1]['rate']:.3e} particle-steps/s  "
                f"(other processes: {runs[-1]['others_cores']:.1f} cores)"
            )
        for th in threads:
            if "yade" in engines:
                runs.append(dict(_timed(engines["yade"].speed, args.yade_steps, th), round=rnd))
                _log(
                    f"  YADE -j{th}             {runs[-1]['rate']:.3e} particle-steps/s  "
                    f"(other processes: {runs[-1]['others_cores']:.1f} cores)"
                )
            if gfw.can_time:
                runs.append(dict(_timed(gfw.speed, args.granflow_steps, th), round=rnd))
                _log(
                    f"  granflow {th} thread(s)  {runs[-1]['rate']:.3e} particle-steps/s  "
                    f"(other processes: {runs[-1]['others_cores']:.1f} cores)"
                )
            if gfw.can_time and args.output_every and hasattr(gfw._module, "measure_output"):
                runs.append(
                    dict(
                        _timed(gfw.speed_output, args.output_steps, th, args.output_every),
                        round=rnd,
                    )
                )
                _log(
                    f"  granflow+h5md {th} thr. {runs[-1]['rate']:.3e} particle-steps/s  "
                    f"(other processes: {runs[-1]['others_cores']:.1f} cores; simulate() "
                    f"writing a frame every {args.output_every} steps)"
                )
            if "lammps" in engines and not args.no_same_bed:
                data = engines["lammps"].work / "data.drum.spun"
                runs.append(
                    dict(_timed(gfw.speed_same_bed, data, args.granflow_steps, th), round=rnd)
                )
                _log(
                    f"  granflow* {th} thread(s) {runs[-1]['rate']:.3e} particle-steps/s  "
                    f"(other processes: {runs[-1]['others_cores']:.1f} cores; LAMMPS's bed)"
                )
            if "lammps" in engines and args.simulate_steps > 0:
                data = engines["lammps"].work / "data.drum.spun"
                runs.append(
                    dict(_timed(gfw.simulate_same_bed, data, args.simulate_steps, th), round=rnd)
                )
                _log(
                    f"  granflow*sim {th} thr.  {runs[-1]['rate']:.3e} particle-steps/s  "
                    f"(other processes: {runs[-1]['others_cores']:.1f} cores; simulate() on "
                    f"LAMMPS's bed, {args.simulate_steps} steps end to end)"
                )
    keys = sorted(
        {(r["engine"], r["threads"]) for r in runs},
        key=lambda k: (not k[0].startswith("granflow"), k),
    )
    table = []
    lmp_by_round = {r["round"]: r["rate"] for r in runs if r["engine"] == "LAMMPS"}
    for eng, th in keys:
        rs = [r for r in runs if (r["engine"], r["threads"]) == (eng, th)]
        rates = [r["rate"] for r in rs]
        ratio = _median(
            [r["rate"] / lmp_by_round[r["round"]] for r in rs if r["round"] in lmp_by_round]
        )
        table.append(
            dict(
                engine=eng,
                threads=th,
                n_beads=rs[0]["n_beads"],
                median=_median(rates),
                low=min(rates),
                high=max(rates),
                vs_lammps=ratio,
                runs=len(rs),
                others_cores=_median([r["others_cores"] for r in rs]),
            )
        )
    _log(
        "\nspeed on the scaled drum (dt = 1.23e-6 s), particle-steps/s; ratio to LAMMPS's 1 rank "
        "of the same round (median over rounds)"
    )
    _log(
        f"(machine: {os.cpu_count()} cores; 'others': cores kept busy by other processes "
        "during the runs, median; granflow*: granflow stepping LAMMPS's bed; granflow*sim: simulate() on it, end to end; granflow+h5md: "
        "simulate() end to end with output)"
    )
    _log(
        f"{'engine':<13} {'threads':>7} {'beads':>6} {'median':>10} {'range':>21} {'x LAMMPS':>9} "
        f"{'others':>7}"
    )
    for row in table:
        _log(
            f"{row['engine']:<13} {row['threads']:>7} {row['n_beads']:>6} {row['median']:>10.3e} "
            f"{row['low']:>10.3e}-{row['high']:<10.3e} {row['vs_lammps']:>9.2f} "
            f"{row['others_cores']:>7.1f}"
        )
    return {"runs": runs, "table": table}


def _accuracy(args, engines, gfw) -> dict:
    dts = [DT_BENCH]
    cases: dict = {}
    phases = [k / args.phases for k in range(args.phases)]
    if "yade" in engines:
        _log("\ntwo-body collisions: YADE ...")
        for (kind, dt), rs in engines["yade"].collisions(dts, args.phases).items():
            cases[("YADE", kind, dt)] = rs
    if "lammps" in engines:
        _log("two-body collisions: LAMMPS ...")
        for kind in ("bead-bead", "bead-wall"):
            for dt in dts:
                cases[("LAMMPS", kind, dt)] = [
                    engines["lammps"].collision(kind, dt, ph) for ph in phases
                ]
    _log("two-body collisions: granflow ...")
    for label, no_tension in (("granflow", False), ("granflow no-tension", True)):
        for kind in ("bead-bead", "bead-wall", "bead-drum"):
            for dt in (DT_BENCH, None):
                rs = [gfw.collision(kind, dt, ph, no_tension) for ph in phases]
                cases[(label + ("" if dt else " default dt"), kind, rs[0]["dt"])] = rs
    rows = []
    for (eng, kind, dt), rs in cases.items():
        en = EN_BB if kind == "bead-bead" else EN_BW  # bead-wall and bead-drum: the drum's
        e, tc = _median([r["e"] for r in rs]), _median([r["tc"] for r in rs])
        tcs = [r["tc"] for r in rs if r["tc"] is not None]
        rows.append(
            dict(
                engine=eng,
                kind=kind,
                dt=dt,
                tc_over_dt=TC / dt,
                en=en,
                e=e,
                e_err=(e - en) / en,
                tc=tc,
                tc_err=(tc - TC) / TC,
                tc_err_range=[(min(tcs) - TC) / TC, (max(tcs) - TC) / TC] if tcs else None,
                phases=len(rs),
            )
        )
    _log(
        f"\nrealised restitution e and contact duration vs requested (tc = {TC:g} s); median over "
        f"{args.phases} contact phases"
    )
    _log(
        f"{'engine':<31} {'contact':<10} {'tc/dt':>6} {'en':>5} {'e':>7} {'e err':>7} "
        f"{'duration':>10} {'tc err':>7}"
    )
    for r in rows:
        _log(
            f"{r['engine']:<31} {r['kind']:<10} {r['tc_over_dt']:>6.1f} {r['en']:>5.2f} {r['e']:>7.4f} "
            f"{100 * r['e_err']:>+6.1f}% {r['tc']:>10.4e} {100 * r['tc_err']:>+6.1f}%"
        )
    return {"rows": rows}


if __name__ == "__main__":
    sys.exit(main())
