"""A run's bits do not depend on how its kernels came to be: compiled in the process or
loaded from numba's cache, in one process or another.

The pair kernels are compiled with ``fastmath``; LLVM may then contract a sum of products
into FMAs differently in the vector body and in the scalar remainder of a vectorised
loop, and a variant of the contact pass that recomputed the squared distance there gave
bits that differed between a fresh compilation and a cached one
(docs/benchmarks/dem.rst, issue 13's fourth round). Tests within one process cannot see
that; this one runs the same steps in three fresh processes sharing an empty cache
directory: the first compiles every kernel, the other two load them, at one and at two
threads. Slow: the first process compiles the whole engine (~1-2 min).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

import granflow  # noqa: F401  (a broken import fails here, not in the subprocess)

RUN = textwrap.dedent(
    """
    import dataclasses, hashlib, sys
    import numpy as np
    import granflow as gf
    from granflow.dem import Engine

    threads = int(sys.argv[1])
    scene = gf.Scene.drum(
        rpm=35, drum_diameter=0.03, drum_length=0.012, bead_diameter=0.002, fill=0.35, seed=4
    )
    e = Engine(scene, dt=1e-5, threads=threads, resort=True)
    e.step(4000)
    smooth = dataclasses.replace(scene.material, friction=0.0)
    frictionless = scene.replace(
        material=smooth, drum=dataclasses.replace(scene.drum, material=smooth)
    )
    e0 = Engine(frictionless, dt=1e-5, threads=threads, resort=True)
    e0.step(4000)
    h = hashlib.sha256()
    for a in (e.x, e.v, e.w, e.hist, e.beads.f, e0.x, e0.v, e0.beads.f):
        h.update(np.ascontiguousarray(a).tobytes())
    print(h.hexdigest(), int((e.touch == 1).sum()))
    """
)


@pytest.mark.slow
def test_bits_do_not_depend_on_compilation_or_cache(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))

    def run(threads: int) -> tuple[str, int]:
        out = subprocess.run(
            [sys.executable, "-c", RUN, str(threads)],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()
        return out[0], int(out[1])

    compiled = run(2)  # compiles every kernel into the empty cache
    cached = run(2)
    cached_one_thread = run(1)
    assert compiled[1] > 50  # a bed in contact: the contact passes ran
    assert cached == compiled
    assert cached_one_thread == compiled
