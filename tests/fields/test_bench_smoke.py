"""The fields benchmark runs end to end (slow: it writes a reference-size file)."""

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
