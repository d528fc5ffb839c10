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


def _granflow_cli(args, *, pythonpath, cwd):
    """Run ``granflow ARGS`` in a fresh interpreter that imports granflow from ``pythonpath``."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "GRANFLOW_BENCHMARKS"}
    env["PYTHONPATH"] = str(pythonpath)
    code = "import sys; from granflow.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_bench_from_an_installed_package_says_it_needs_a_checkout(tmp_path):
    import shutil

    # an installed layout: site-packages/granflow without the checkout's benchmarks/ beside it
    site = tmp_path / "site-packages"
    shutil.copytree(
        pathlib.Path(__file__).parents[2] / "granflow",
        site / "granflow",
        ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"),
    )
    proc = _granflow_cli(["bench", "dem"], pythonpath=site, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr  # one line, no traceback
    assert lines[0].startswith("granflow bench needs a source checkout (no benchmarks/ beside ")
    for hint in (
        "git clone",
        "pip install -e .",
        "make bench",
        "--benchmarks-dir",
        "GRANFLOW_BENCHMARKS",
    ):
        assert hint in lines[0], hint


def test_bench_dir_from_the_option_or_the_environment(tmp_path, monkeypatch, capsys):
    from granflow.cli import main

    # a checkout's benchmarks/ elsewhere: --benchmarks-dir, or the environment variable
    bench = tmp_path / "bench"
    bench.mkdir()
    (bench / "bench_hello.py").write_text(
        "def main(argv):\n    print('hello', *argv)\n    return 0\n"
    )
    monkeypatch.delenv("GRANFLOW_BENCHMARKS", raising=False)
    assert main(["bench", "--benchmarks-dir", str(bench), "hello", "--x", "1"]) == 0
    assert capsys.readouterr().out.splitlines() == ["== granflow bench hello", "hello --x 1"]
    monkeypatch.setenv("GRANFLOW_BENCHMARKS", str(bench))
    assert main(["bench", "all"]) == 0 and "hello" in capsys.readouterr().out
    assert main(["bench", "--benchmarks-dir", str(tmp_path / "nope"), "dem"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"granflow bench: --benchmarks-dir '{tmp_path / 'nope'}' is not a folder; point it at "
        "the benchmarks/ folder of a granflow source checkout"
    )
    monkeypatch.setenv("GRANFLOW_BENCHMARKS", str(tmp_path / "nope"))
    assert main(["bench", "dem"]) == 2
    assert capsys.readouterr().err.startswith("granflow bench: $GRANFLOW_BENCHMARKS '")


def test_bench_in_the_checkout_finds_its_benchmarks():
    from granflow import _bench

    folder = _bench.benchmarks_dir()
    assert folder == pathlib.Path(__file__).parents[2] / "benchmarks"
    assert {"dem", "fields", "readers"} <= set(_bench.available(folder))


def test_bench_readers_tiny_runs(capsys):
    """The readers benchmark on a tiny file: it writes a valid trajectory and prints its table."""
    path = pathlib.Path(__file__).parents[2] / "benchmarks" / "bench_readers.py"
    spec = importlib.util.spec_from_file_location("granflow_bench_readers_smoke", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--beads", "300", "--contacts", "600", "--frames", "2", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    assert "raw h5py: position, velocity, contacts" in out and "peak traced memory" in out
