"""A mutation fuzzer of granflow's readers (issue 14: "the fuzzer kept in the repository").

A small valid granflow file (:func:`seed`) is mutated by hypothesis-chosen operations
(:data:`MUTATIONS`): byte flips in dataset values, garbage or deleted attributes and units,
deleted groups and datasets, resized or retyped datasets, link loops and dangling links,
raw byte flips anywhere in the file. Each mutated file is then read through every public
door (:func:`check`: ``granflow.open`` with its fields computed, ``universe`` iterated,
the raw reader, observables, parameters, the frame count, and ``report`` on some cases).

Every case must end in a correct result or a documented exception, a
:class:`granflow.errors.TrajectoryError` (or ``FileNotFoundError``); anything else is a
finding: another exception (``undocumented``), a signal (``crash``), running past the
timeout (``hang``), or the memory cap (``MemoryError`` counts as undocumented).

Isolation: one worker process (:class:`Worker`) imports granflow once and compiles what
the readers need on the seed; it then forks a child per case, with ``RLIMIT_AS`` set to
:data:`MEMORY_CAP` and ``alarm`` to :data:`TIMEOUT_S`; a child that dies or hangs takes
nothing with it. Run it by hand with ``python tests/reliability/fuzz.py N`` (N cases,
counts printed), or through ``tests/reliability/test_fuzz.py``.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import traceback

#: per-case limits of the child process
TIMEOUT_S = 20.0
MEMORY_CAP = 3 << 30  # bytes of address space

OUTCOMES = ("ok", "documented", "undocumented", "crash", "hang")


# ----------------------------------------------------------------------------- the seed
def seed(path) -> None:
    """Write the small valid file every case starts from (6 beads, 3 frames)."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from helpers import write_file

    write_file(path, frames=3, n=6)


# ----------------------------------------------------------------------------- mutations
GARBAGE_ATTRS = [
    b"\xff\xfe\x80 m",
    "0 m",
    "-1 m s-1",
    "",
    "m^^2",
    "nan m",
    "1e400 m",
    "furlong",
    3,
    -1.5,
    [1, 2],
    "m s-1",
    "kg",
    "1e-30 m",
]
SPECIAL_VALUES = [
    float("nan"),
    float("inf"),
    -float("inf"),
    0.0,
    -1.0,
    1e308,
    1e-300,
    2**62,
    -(2**62),
    2**31,
    1e30,
]


def _objects(f):
    """(name, h5py object) of every group and dataset, in a stable order."""
    import h5py

    out = []

    def visit(name, obj):
        out.append((name, obj))

    f.visititems(visit)
    return [
        (n, o)
        for n, o in sorted(out, key=lambda x: x[0])
        if isinstance(o, (h5py.Group, h5py.Dataset))
    ]


def apply(path, mutation: dict) -> str:
    """Apply one mutation (a JSON-able dict) to the file at ``path``; describe it."""
    import h5py
    import numpy as np

    kind = mutation["kind"]
    if kind == "raw_bytes":
        size = os.path.getsize(path)
        with open(path, "r+b") as fh:
            for pos, byte in mutation["flips"]:
                fh.seek(int(pos * size) % size)
                fh.write(bytes([byte]))
        return f"raw bytes {mutation['flips']}"
    with h5py.File(path, "r+") as f:
        objs = _objects(f)
        name, obj = objs[mutation["target"] % len(objs)]
        datasets = [(n, o) for n, o in objs if isinstance(o, h5py.Dataset)]
        dname, ds = datasets[mutation["target"] % len(datasets)]
        if kind == "value":
            if ds.size == 0 or ds.dtype.kind not in "biuf":
                return f"value: {dname} skipped (empty or not numeric)"
            data = ds[()]
            flat = data.reshape(-1)
            i = mutation["index"] % flat.size
            value = SPECIAL_VALUES[mutation["value"] % len(SPECIAL_VALUES)]
            if flat.dtype.kind in "iu":
                info = np.iinfo(flat.dtype)
                value = int(np.clip(value if np.isfinite(value) else -1, info.min, info.max))
            flat[i] = value
            ds[...] = data.reshape(ds.shape)
            return f"value: {dname}[{i}] = {value!r}"
        if kind == "bitflip":
            if ds.size == 0 or ds.dtype.kind not in "biuf":
                return f"bitflip: {dname} skipped"
            raw = bytearray(ds[()].tobytes())
            bit = mutation["index"] % (8 * len(raw))
            raw[bit // 8] ^= 1 << (bit % 8)
            ds[...] = np.frombuffer(bytes(raw), dtype=ds.dtype).reshape(ds.shape)
            return f"bitflip: {dname} bit {bit}"
        if kind == "attr_garbage":
            keys = sorted(obj.attrs) or ["unit"]
            key = keys[mutation["index"] % len(keys)]
            value = GARBAGE_ATTRS[mutation["value"] % len(GARBAGE_ATTRS)]
            if isinstance(value, bytes):
                obj.attrs[key] = np.void(value) if mutation["index"] % 2 else value
            else:
                obj.attrs[key] = value
            return f"attr: {name}.attrs[{key!r}] = {value!r}"
        if kind == "attr_delete":
            keys = sorted(obj.attrs)
            if not keys:
                return f"attr delete: {name} has none"
            key = keys[mutation["index"] % len(keys)]
            del obj.attrs[key]
            return f"attr delete: {name}.attrs[{key!r}]"
        if kind == "delete":
            del f[name]
            return f"delete: {name}"
        if kind == "resize":
            if ds.maxshape[0] is None and ds.ndim:
                new = max(0, ds.shape[0] + mutation["value"] % 7 - 3)
                ds.resize(new, axis=0)
                return f"resize: {dname} to {new} rows"
            data = ds[()]
            del f[dname]
            arr = np.asarray(data)
            arr = arr.reshape(-1)[: max(0, arr.size - 1)] if arr.ndim else np.array([arr, arr])
            f[dname] = arr
            return f"reshape: {dname} to {arr.shape}"
        if kind == "retype":
            data = ds[()]
            del f[dname]
            choice = mutation["value"] % 4
            if choice == 0:
                f[dname] = (
                    np.asarray(data).astype(np.complex128)
                    if np.asarray(data).dtype.kind in "biuf"
                    else np.zeros(3, complex)
                )
            elif choice == 1:
                f[dname] = "not numbers"
            elif choice == 2:
                f[dname] = np.zeros((2, 2, 2, 2))
            else:
                f.create_group(dname)
            return f"retype {choice}: {dname}"
        if kind == "link":
            parent = obj.parent
            base = name.rsplit("/", 1)[-1]
            del f[name]
            choice = mutation["value"] % 3
            if choice == 0:
                parent[base] = h5py.SoftLink(f"/{name}")  # a loop onto itself
            elif choice == 1:
                parent[base] = h5py.SoftLink("/no/such/object")
            else:
                parent[base] = h5py.ExternalLink("no-such-file.h5", "/x")
            return f"link {choice}: {name}"
    raise ValueError(f"unknown mutation {mutation!r}")


MUTATIONS = (
    "value",
    "bitflip",
    "attr_garbage",
    "attr_delete",
    "delete",
    "resize",
    "retype",
    "link",
    "raw_bytes",
)


def mutation_strategy():
    """A hypothesis strategy of mutation dicts (1 to 3 operations per case)."""
    from hypothesis import strategies as st

    one = st.fixed_dictionaries(
        {
            "kind": st.sampled_from(MUTATIONS),
            "target": st.integers(0, 10_000),
            "index": st.integers(0, 10_000),
            "value": st.integers(0, 10_000),
            "flips": st.lists(
                st.tuples(st.floats(0, 1, allow_nan=False), st.integers(0, 255)),
                min_size=1,
                max_size=8,
            ),
        }
    )
    return st.lists(one, min_size=1, max_size=3)


# ----------------------------------------------------------------------------- the check
def check(path, out_dir=None, with_report: bool = False) -> str:
    """Read ``path`` through every public door; return a summary (raises on refusal)."""
    import warnings

    import numpy as np

    import granflow as gf
    from granflow.h5md import H5MDSource, n_frames, read_observables, read_parameters
    from granflow.readers import universe

    warnings.simplefilter("ignore")
    n_frames(path)
    read_parameters(path)
    try:
        read_observables(path)
    except gf.errors.MissingDataError:
        pass
    with H5MDSource(path) as src:
        for t in range(src.n_frames):
            src.read_frame(t, elements=tuple(src.elements))
            src.read_contacts(t)
            src.box(t)
    with gf.open(path) as ds:
        ds.load()
        for _name, var in ds.data_vars.items():
            np.asarray(var.values)
    u = universe(path)
    for _ in u.trajectory:
        pass
    u.trajectory.close()
    if with_report and out_dir is not None:
        from granflow.report import report

        report(path, os.path.join(out_dir, "report"), only=["map_pressure"])
    return "ok"


def _documented(exc: BaseException) -> bool:
    from granflow.errors import TrajectoryError

    return isinstance(exc, (TrajectoryError, FileNotFoundError))


# ----------------------------------------------------------------------------- the worker
def _run_child(path, with_report, wfd) -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))
    signal.alarm(int(TIMEOUT_S) + 1)
    try:
        check(path, os.path.dirname(path), with_report)
        result = {"outcome": "ok", "detail": ""}
    except BaseException as exc:  # noqa: BLE001 - classified, that is the point
        outcome = "documented" if _documented(exc) else "undocumented"
        detail = f"{type(exc).__name__}: {exc}"
        if outcome == "undocumented":
            frames = [ln for ln in traceback.format_exception(exc) if "granflow" in ln]
            detail += "\n" + "".join(frames[-4:])
        result = {"outcome": outcome, "detail": detail[:3000]}
    os.write(wfd, json.dumps(result).encode())
    os._exit(0)


def _one_case(path, with_report: bool) -> dict:
    rfd, wfd = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        os.close(rfd)
        try:
            _run_child(path, with_report, wfd)
        finally:
            os._exit(3)
    os.close(wfd)
    chunks = []
    deadline = TIMEOUT_S
    import time

    end = time.monotonic() + deadline
    while True:
        left = end - time.monotonic()
        if left <= 0:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            os.close(rfd)
            return {"outcome": "hang", "detail": f"no result in {TIMEOUT_S} s"}
        ready, _, _ = select.select([rfd], [], [], left)
        if ready:
            data = os.read(rfd, 1 << 16)
            if not data:
                break
            chunks.append(data)
    os.close(rfd)
    _, status = os.waitpid(pid, 0)
    if os.WIFSIGNALED(status):
        sig = os.WTERMSIG(status)
        outcome = "hang" if sig == signal.SIGALRM else "crash"
        return {"outcome": outcome, "detail": f"signal {signal.Signals(sig).name}"}
    if not chunks:
        return {"outcome": "crash", "detail": f"exit status {os.WEXITSTATUS(status)}, no result"}
    return json.loads(b"".join(chunks))


def worker_main() -> None:
    """Worker loop: JSON lines in ({"path": ..., "report": bool}), JSON lines out."""
    with tempfile.TemporaryDirectory() as tmp:  # compile what the readers need, once
        warm = os.path.join(tmp, "seed.h5")
        seed(warm)
        check(warm, tmp, with_report=False)
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        req = json.loads(line)
        print(json.dumps(_one_case(req["path"], req.get("report", False))), flush=True)


class Worker:
    """The forking worker process, driven from the test process."""

    def __init__(self):
        here = os.path.dirname(os.path.abspath(__file__))
        root = os.path.dirname(os.path.dirname(here))
        env = dict(
            os.environ,
            PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""),
            NUMBA_NUM_THREADS="1",
            OMP_NUM_THREADS="1",
        )
        self.proc = subprocess.Popen(
            [sys.executable, os.path.abspath(__file__), "--worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        ready = self.proc.stdout.readline()
        if not ready.strip():
            raise RuntimeError("the fuzz worker did not start")

    def run(self, path, report: bool = False) -> dict:
        self.proc.stdin.write(json.dumps({"path": os.fspath(path), "report": report}) + "\n")
        self.proc.stdin.flush()
        return json.loads(self.proc.stdout.readline())

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(30)


def fuzz(n_cases: int, seed_value: int = 0) -> dict:
    """Run ``n_cases`` random cases (no hypothesis shrinking); counts by outcome."""
    import random
    import shutil

    rng = random.Random(seed_value)
    counts = dict.fromkeys(OUTCOMES, 0)
    findings = []
    worker = Worker()
    with tempfile.TemporaryDirectory() as tmp:
        base = os.path.join(tmp, "seed.h5")
        seed(base)
        for k in range(n_cases):
            case = os.path.join(tmp, f"case{k}")
            os.makedirs(case)
            path = os.path.join(case, "run.h5")
            shutil.copy(base, path)
            muts = [
                {
                    "kind": rng.choice(MUTATIONS),
                    "target": rng.randrange(10_000),
                    "index": rng.randrange(10_000),
                    "value": rng.randrange(10_000),
                    "flips": [(rng.random(), rng.randrange(256)) for _ in range(rng.randint(1, 8))],
                }
                for _ in range(rng.randint(1, 3))
            ]
            try:
                what = "; ".join(apply(path, m) for m in muts)
            except Exception as exc:  # noqa: BLE001 - h5py refused the mutation itself
                what = f"mutation failed: {exc}"
            result = worker.run(path, report=k % 10 == 0)
            counts[result["outcome"]] += 1
            if result["outcome"] not in ("ok", "documented"):
                findings.append({"case": k, "mutation": what, **result})
            shutil.rmtree(case)
    worker.close()
    return {"counts": counts, "findings": findings}


if __name__ == "__main__":
    if sys.argv[1:] == ["--worker"]:
        worker_main()
    else:
        out = fuzz(
            int(sys.argv[1]) if len(sys.argv) > 1 else 50,
            int(sys.argv[2]) if len(sys.argv) > 2 else 0,
        )
        print(json.dumps(out["counts"]))
        for f in out["findings"]:
            print(json.dumps(f)[:1500])
