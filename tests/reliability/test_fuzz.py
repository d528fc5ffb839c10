"""The mutation fuzzer (tests/reliability/fuzz.py) as tests: every case ends in a correct
result or a documented exception; never a crash, a hang or another exception.

``make test`` runs a few dozen hypothesis cases (about 15 s); ``make test-all`` adds a few
hundred (the ``slow`` one).
"""

from __future__ import annotations

import os
import shutil
import sys

import pytest
from hypothesis import HealthCheck, given, settings

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fuzz


@pytest.fixture(scope="module")
def worker():
    w = fuzz.Worker()
    yield w
    w.close()


@pytest.fixture(scope="module")
def seed_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "seed.h5"
    fuzz.seed(path)
    return path


def _case(worker, seed_file, tmp_path_factory, mutations, report=False):
    case = tmp_path_factory.mktemp("case")
    path = case / "run.h5"
    shutil.copy(seed_file, path)
    try:
        what = "; ".join(fuzz.apply(path, m) for m in mutations)
    except Exception as exc:  # noqa: BLE001 - h5py refused to make the mutation
        what = f"(mutation not applied: {exc})"
    result = worker.run(path, report=report)
    shutil.rmtree(case, ignore_errors=True)
    assert result["outcome"] in ("ok", "documented"), f"{what}\n{result['detail']}"


_SETTINGS = dict(
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@settings(max_examples=40, **_SETTINGS)
@given(mutations=fuzz.mutation_strategy())
def test_fuzz_quick(worker, seed_file, tmp_path_factory, mutations):
    _case(worker, seed_file, tmp_path_factory, mutations)


@pytest.mark.slow
@settings(max_examples=300, **_SETTINGS)
@given(mutations=fuzz.mutation_strategy())
def test_fuzz_many(worker, seed_file, tmp_path_factory, mutations):
    _case(worker, seed_file, tmp_path_factory, mutations, report=mutations[0]["index"] % 10 == 0)


def test_the_seed_reads_correctly(worker, seed_file):
    assert worker.run(seed_file)["outcome"] == "ok"


def test_the_worker_reports_crashes_and_hangs(worker, tmp_path):
    """The harness itself: a segfault and a hang in the child are seen as such."""
    import json
    import subprocess

    code = (
        "import sys, os, signal, json; sys.path.insert(0, sys.argv[1]); import fuzz\n"
        "fuzz.TIMEOUT_S = 2\n"
        "fuzz.check = lambda *a, **k: os.kill(os.getpid(), signal.SIGSEGV)\n"
        "a = fuzz._one_case('x', False)\n"
        "fuzz.check = lambda *a, **k: __import__('time').sleep(60)\n"
        "b = fuzz._one_case('x', False)\n"
        "print(json.dumps([a['outcome'], b['outcome']]))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, os.path.dirname(fuzz.__file__)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert json.loads(out.stdout) == ["crash", "hang"], out.stderr
