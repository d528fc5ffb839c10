"""granflow demo and the cached example runs of the gallery (granflow.data).

The fast tests run the demo pipeline (simulate, then report, then print the paths) on a
tiny drum; the slow one runs ``granflow demo`` itself on the default scaled drum, as
``make demo`` does.
"""

from __future__ import annotations

import h5py
import pytest

import granflow._demo as demo_mod
from granflow import data
from granflow.cli import build_parser, main
from granflow.report import FIGURES
from granflow.sweep import run_complete

TINY = {"rpm": 35, "drum_diameter": 0.048, "drum_length": 0.009, "fill": 0.35, "seed": 0}


def test_demo_pipeline_on_a_tiny_drum(tmp_path):
    run, index = demo_mod.demo(
        tmp_path / "demo",
        scene=TINY,
        duration=0.03,
        settle=0.01,
        snapshot_every=500,
        progress=False,
    )
    assert run == tmp_path / "demo" / "run.h5" and run_complete(run, 0.03)
    assert index == tmp_path / "demo" / "report" / "index.html" and index.is_file()
    with h5py.File(run, "r") as f:
        t = f["particles/beads/position/time"][()]
    first = data.steady_frame(run, 0.01)
    assert t[first] >= 0.01 - 1e-12 and t[first - 1] < 0.01  # the transient is left out
    text = index.read_text(encoding="utf-8")
    assert f"from frame {first}" in text
    for name in FIGURES:  # every figure is on the page, as an image or a note
        assert f'id="{name}"' in text
    # a second demo reuses the finished run; overwrite=True simulates it anew
    mtime = run.stat().st_mtime_ns
    demo_mod.demo(
        tmp_path / "demo",
        scene=TINY,
        duration=0.03,
        settle=0.01,
        snapshot_every=500,
        progress=False,
    )
    assert run.stat().st_mtime_ns == mtime
    demo_mod.demo(
        tmp_path / "demo",
        scene=TINY,
        duration=0.03,
        settle=0.01,
        snapshot_every=500,
        progress=False,
        overwrite=True,
    )
    assert run.stat().st_mtime_ns != mtime
    with pytest.raises(
        ValueError,
        match=r"settle \(0.05 s\) must be in \[0, duration = "
        r"0.03 s\)",
    ):
        demo_mod.demo(tmp_path / "x", scene=TINY, duration=0.03, settle=0.05, progress=False)


def test_demo_command_line():
    args = build_parser().parse_args(
        ["demo", "-o", "out", "--duration", "0.5", "-q", "--overwrite"]
    )
    assert (args.output, args.duration, args.quiet, args.overwrite) == ("out", 0.5, True, True)
    assert args.func is demo_mod._command


def test_example_run_is_simulated_once_and_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("GRANFLOW_DATA", str(tmp_path))
    monkeypatch.setitem(
        data.RUNS,
        "tiny",
        {"scene": TINY, "duration": 0.004, "snapshot_every": 500, "settle": 0.002},
    )
    path = data.run("tiny")
    assert path.parent == tmp_path and run_complete(path, 0.004)
    mtime = path.stat().st_mtime_ns
    assert data.run("tiny") == path and path.stat().st_mtime_ns == mtime
    # the recipe's settle time: 0.002 s is frame 2 of frames every 500 steps of 2 us (1 ms)
    assert data.steady_frame(path) == 2 == data.steady_frame(path, 0.002)
    assert data.steady_frame(path, 1.0) == 4  # past the end: the last frame (5 frames)
    monkeypatch.setitem(
        data.RUNS, "tiny", {"scene": TINY, "duration": 0.006, "snapshot_every": 500, "settle": 0.0}
    )
    other = data.run("tiny")  # a changed recipe is a new run
    assert other != path and run_complete(other, 0.006)
    with pytest.raises(
        ValueError,
        match=r"is not an example run of granflow.data.run\(\); "
        r"pass settle=",
    ):
        data.steady_frame(path)  # made from the former recipe: its settle is unknown
    with pytest.raises(KeyError, match=r"unknown example run 'nope'; expected one of"):
        data.run("nope")


def test_cache_dir_follows_the_environment(tmp_path, monkeypatch):
    for var in ("GRANFLOW_DATA", "GRANFLOW_EXAMPLE_CACHE", "XDG_CACHE_HOME"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert data.cache_dir() == tmp_path / "home" / ".cache" / "granflow"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert data.cache_dir() == tmp_path / "xdg" / "granflow"
    monkeypatch.setenv("GRANFLOW_EXAMPLE_CACHE", str(tmp_path / "old"))  # the former name
    assert data.cache_dir() == tmp_path / "old"
    monkeypatch.setenv("GRANFLOW_DATA", str(tmp_path / "new"))  # wins over the former name
    assert data.cache_dir() == tmp_path / "new"


def test_sweep_runs_are_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("GRANFLOW_DATA", str(tmp_path))
    recipe = {
        "rpm": [20, 40],
        "scene": {k: TINY[k] for k in ("drum_diameter", "drum_length", "fill")},
        "settle": 0.002,
        "duration": 0.002,
        "snapshot_every": 500,
        "settle_snapshot_every": 1000,
    }
    for key, value in recipe.items():
        monkeypatch.setitem(data.SWEEP, key, value)
    first = data.sweep_runs(workers=1)
    assert first.out_dir.parent == tmp_path and first.out_dir.name.startswith("sweep-")
    assert first.rpm == [20, 40] and not first.reused
    assert all(run_complete(p, 0.002) for p in first.runs[0])
    again = data.sweep_runs(workers=1)  # every file found in the cache
    assert again.out_dir == first.out_dir and len(again.reused) == 4


def test_public_data_api_is_documented():
    import inspect

    for name in data.__all__:
        obj = getattr(data, name)
        if callable(obj):
            doc = inspect.getdoc(obj) or ""
            assert "Returns" in doc or "Parameters" in doc, name


@pytest.mark.slow
def test_granflow_demo_default_scene(tmp_path, capsys):
    """``make demo``: the default drum end to end (minutes on 2 cores)."""
    assert main(["demo", "-o", str(tmp_path), "-q"]) == 0
    run, index = capsys.readouterr().out.strip().splitlines()[-2:]
    assert run == str((tmp_path / "run.h5").resolve())
    assert run_complete(run, demo_mod.DEMO["duration"])
    text = (tmp_path / "report" / "index.html").read_text(encoding="utf-8")
    assert index == str((tmp_path / "report" / "index.html").resolve())
    assert 'class="note"' not in text  # every figure drawn on the default drum
