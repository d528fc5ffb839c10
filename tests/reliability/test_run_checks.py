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


def _cli_small(out, *extra):
    return subprocess.run(
        [sys.executable, "-m", "granflow.cli", "simulate", "--rpm", "35", "--drum-diameter",
         "0.03", "--drum-length", "0.012", "--fill", "0.3", "--no-progress", "-o", str(out),
         *extra],
        capture_output=True, text=True, env=env(), timeout=300,
    )  # fmt: skip


def test_dt_near_the_one_contact_limit_is_refused_in_one_line(tmp_path):
    """0.9 x the one-contact limit ran "OK" with the kinetic energy x10^5 (issue 14 row 6);
    a drum loses energy conservation from 0.5 x (docs/stability.rst): refused above 0.4 x."""
    scene = gf.Scene.drum(**SMALL)
    limit = _simulate.stability_limit(scene)
    out = tmp_path / "run.h5"
    done = _cli_small(out, "--dt", repr(float(0.9 * limit)), "--duration", "0.05")
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "above the limit of a packing" in done.stderr
    assert not out.exists()


def test_a_blow_up_stops_with_the_documented_error_and_the_file_stays_valid(tmp_path):
    """dt at the one-contact limit (allowed with dt_limit="contact") blows a drum up."""
    import warnings

    from granflow.errors import TimeStepError, TimeStepWarning, UnstableRunError

    scene = gf.Scene.drum(**SMALL)
    limit = _simulate.stability_limit(scene)
    out = tmp_path / "run.h5"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TimeStepWarning)
        warnings.simplefilter("ignore", EscapedBeadsWarning)
        with pytest.raises(UnstableRunError, match=r"became unstable .* frames before") as err:
            gf.simulate(scene, out, duration=0.2, dt=0.999 * limit, snapshot_every=20,
                        progress=False, dt_limit="contact")  # fmt: skip
    assert isinstance(err.value, TimeStepError) and isinstance(err.value, FloatingPointError)
    frames = n_frames(out)
    assert frames >= 1
    with H5MDSource(out) as src:  # every committed frame reads and is finite
        for t in range(frames):
            assert np.isfinite(src.read("position", t)).all()
    with gf.open(out) as ds:
        assert ds.sizes["time"] == frames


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


def test_dt_above_the_measured_dense_limit_is_refused_or_warned():
    from granflow.errors import TimeStepError, TimeStepWarning

    scene = gf.Scene.drum(**SMALL)
    limit = _simulate.stability_limit(scene)
    with pytest.raises(TimeStepError, match=r"0.50 x the one-contact stability limit"):
        _simulate.check_dt(scene, 0.5 * limit)
    with pytest.warns(TimeStepWarning, match=r"0.50 x .* a packing will blow up"):
        _simulate.check_dt(scene, 0.5 * limit, dt_limit="contact")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", TimeStepWarning)
        _simulate.check_dt(scene, _simulate.default_dt(scene))
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        _simulate.check_dt(scene, 0.4 * limit)  # allowed; only tc/dt is warned
    assert [str(w.message) for w in seen if "packing" in str(w.message)] == []


def test_the_count_of_beads_outside_the_drum_is_recorded_and_noted(tmp_path):
    """Issue 14 row 8: rpm 1e6, speed 1e3 m/s, gravity 1e6 m/s^2 throw beads out of the
    drum; the file records how many per frame and granflow.open notes it from the record."""
    from granflow.h5md import read_observables
    from granflow.h5md.layout import OUTSIDE_DRUM

    scene = gf.Scene.drum(**{**SMALL, "rpm": 1e6}, gravity=(0.0, 0.0, -1e6), speed=1e3)
    out = tmp_path / "run.h5"
    with pytest.warns(EscapedBeadsWarning, match="outside the drum"):
        try:
            gf.simulate(scene, out, duration=0.001, snapshot_every=50, progress=False)
        except FloatingPointError:
            pass  # a blow-up after the escape is allowed; the frames before are kept
    counts = read_observables(out).values[OUTSIDE_DRUM]
    assert counts[0] == 0 and counts.max() > 0
    with pytest.warns(EscapedBeadsWarning, match=r"recorded up to \d+ of 110 beads outside"):
        ds = gf.open(out)
    assert f"/observables/{OUTSIDE_DRUM}" in str(ds.attrs)
    ds.close()
    # a quiet run records zeros and opens without a note
    quiet = tmp_path / "quiet.h5"
    gf.simulate(gf.Scene.drum(**SMALL), quiet, duration=0.001, snapshot_every=100, progress=False)
    assert (read_observables(quiet).values[OUTSIDE_DRUM] == 0).all()
    with gf.open(quiet) as ds:
        assert "outside" not in str(ds.attrs)
