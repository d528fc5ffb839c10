"""Issue 14 rows 6, 8, 12: a run that blows up or escapes the drum says so; a run of
more than 10^8 steps says so up front."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import granflow as gf
from granflow.dem import _simulate
from granflow.errors import EscapedBeadsWarning, LongRunWarning
from granflow.h5md import H5MDSource, n_frames

from .helpers import env

SMALL = dict(rpm=35, drum_diameter=0.03, drum_length=0.012, fill=0.3)


def test_a_long_plan_is_announced(tmp_path, monkeypatch):
    monkeypatch.setattr(_simulate, "MANY_STEPS", 100)
    scene = gf.Scene.drum(**SMALL)
    with pytest.warns(LongRunWarning, match=r"plans .* steps .* h at"):
        gf.simulate(
            scene, tmp_path / "run.h5", duration=0.0005, snapshot_every=10_000, progress=False
        )


def test_beads_outside_the_drum_are_detected(tmp_path):
    scene = gf.Scene.drum(**SMALL, gravity=(0.0, 0.0, -1e6), speed=1e3)
    with pytest.warns(EscapedBeadsWarning, match="outside the drum"):
        try:
            gf.simulate(
                scene, tmp_path / "run.h5", duration=0.001, snapshot_every=50, progress=False
            )
        except (FloatingPointError, ValueError):
            pass  # blowing up is allowed too; leaving silently is not


def test_a_blow_up_is_one_line_in_the_cli_and_the_file_stays_valid(tmp_path):
    scene = gf.Scene.drum(**SMALL)
    limit = _simulate.stability_limit(scene)
    out = tmp_path / "run.h5"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "granflow.cli",
            "simulate",
            "--rpm",
            "35",
            "--drum-diameter",
            "0.03",
            "--drum-length",
            "0.012",
            "--fill",
            "0.3",
            "--dt",
            repr(float(0.999 * limit)),
            "--duration",
            "0.05",
            "--snapshot-every",
            "20",
            "--no-progress",
            "-o",
            str(out),
        ],
        capture_output=True,
        text=True,
        env=env(),
        timeout=300,
    )
    errors = [ln for ln in done.stderr.splitlines() if "error:" in ln]
    assert "Traceback" not in done.stderr, done.stderr
    if done.returncode:
        assert done.returncode == 2 and len(errors) == 1, done.stderr
    else:  # it survived; then no bead may have left silently
        assert "outside the drum" in done.stderr or not errors
    frames = n_frames(out)
    with H5MDSource(out) as src:  # every committed frame reads and is finite
        for t in range(frames):
            assert np.isfinite(src.read("position", t)).all()


def test_granflow_open_notes_beads_outside_the_grid(tmp_path):
    from .helpers import frame, writer

    path = tmp_path / "run.h5"
    with writer(path) as w:
        w._file["parameters"].attrs.update({"drum_radius": 0.01})
        for k in range(2):
            fr = frame(k)
            if k == 1:
                fr["position"][2] = [1.0, 0.0, 0.0]  # a bead 1 m from a 1 cm drum
            w.append(10 * k, 1e-5 * k, **fr)
    with pytest.warns(EscapedBeadsWarning, match="1 of 4 beads of frame 1 lie outside"):
        ds = gf.open(path)
    assert "beads outside the grid" in str(ds.attrs)
    ds.close()


def test_dt_above_the_measured_dense_limit_warns():
    from granflow.errors import TimeStepWarning

    scene = gf.Scene.drum(**SMALL)
    limit = _simulate.stability_limit(scene)
    with pytest.warns(TimeStepWarning, match=r"0.60 x the one-contact stability limit"):
        _simulate.check_dt(scene, 0.6 * limit)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", TimeStepWarning)
        _simulate.check_dt(scene, _simulate.default_dt(scene))
