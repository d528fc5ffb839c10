"""The fields benchmark runs end to end (slow: it writes a reference-size file), and
``granflow bench`` finds its benchmarks/ or says it needs a source checkout."""

import importlib.util
import pathlib

import pytest


@pytest.mark.slow
def test_bench_fields_quick_runs(capsys):
    path = pathlib.Path(__file__).parents[2] / "benchmarks" / "bench_fields.py"
    spec = importlib.util.spec_from_file_location("granflow_bench_fields_smoke", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--quick"]) == 0
    out = capsys.readouterr().out
    assert "read + moments + derive (all fields)" in out and "peak" in out
    assert "componentwise" in out


def _granflow_cli(args, *, pythonpath, cwd, env_extra=None):
    """Run ``granflow ARGS`` in a fresh interpreter that imports granflow from ``pythonpath``."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "GRANFLOW_BENCHMARKS"}
    env.update(PYTHONPATH=str(pythonpath), **(env_extra or {}))
    code = "import sys; from granflow.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def test_bench_from_an_installed_package_says_it_needs_a_checkout(tmp_path):
    import shutil

    # an installed layout: site-packages/granflow without the checkout's benchmarks/ beside it
    site = tmp_path / "site-packages"
    shutil.copytree(pathlib.Path(__file__).parents[2] / "granflow", site / "granflow",
                    ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    proc = _granflow_cli(["bench", "dem"], pythonpath=site, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr  # one line, no traceback
    assert lines[0].startswith("granflow bench needs a source checkout (no benchmarks/ beside ")
    for hint in ("git clone", "pip install -e .", "make bench", "--benchmarks-dir",
                 "GRANFLOW_BENCHMARKS"):
        assert hint in lines[0], hint

    # --benchmarks-dir, or the environment variable, points at a checkout's folder
    bench = tmp_path / "bench"
    bench.mkdir()
    (bench / "bench_hello.py").write_text(
        "def main(argv):\n    print('hello', *argv)\n    return 0\n")
    proc = _granflow_cli(["bench", "--benchmarks-dir", str(bench), "hello", "--x", "1"],
                         pythonpath=site, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == ["== granflow bench hello", "hello --x 1"]
    proc = _granflow_cli(["bench", "all"], pythonpath=site, cwd=tmp_path,
                         env_extra={"GRANFLOW_BENCHMARKS": str(bench)})
    assert proc.returncode == 0 and "hello" in proc.stdout, proc.stderr
    proc = _granflow_cli(["bench", "--benchmarks-dir", str(tmp_path / "nope"), "dem"],
                         pythonpath=site, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (f"granflow bench: --benchmarks-dir '{tmp_path / 'nope'}' is "
                                   "not a folder; point it at the benchmarks/ folder of a "
                                   "granflow source checkout")


def test_bench_in_the_checkout_finds_its_benchmarks():
    from granflow import _bench

    folder = _bench.benchmarks_dir()
    assert folder == pathlib.Path(__file__).parents[2] / "benchmarks"
    assert {"dem", "fields", "readers"} <= set(_bench.available(folder))
