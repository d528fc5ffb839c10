"""``benchmarks/bench_open.py`` runs on a small file and reports a ratio for each case."""

import importlib.util
import json
import pathlib


def test_bench_open_small_run(tmp_path, capsys):
    path = pathlib.Path(__file__).parents[2] / "benchmarks" / "bench_open.py"
    spec = importlib.util.spec_from_file_location("granflow_bench_open_smoke", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "open.json"
    argv = ["--frames", "2", "--repeat", "1", "--beads", "3000", "--files", str(tmp_path)]
    assert mod.main([*argv, "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert set(rows) == {f"{c}, {z}" for c in ("no contacts", "contacts") for z in ("none", "gzip")}
    for r in rows.values():
        assert r["raw_s"] > 0 and r["cold_s"] > 0 and r["warm_s"] > 0
    assert "no contacts, none" in capsys.readouterr().out
