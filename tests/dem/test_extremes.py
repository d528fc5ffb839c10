"""Issue 12 item 4: the extremes of a drum run give a clear result or a clear error.

The measured figures behind each are in docs/stability.rst.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import granflow as gf
from granflow.errors import CentrifugeWarning, FeatureError, SceneError, TimeStepWarning

SMALL = dict(drum_diameter=0.03, drum_length=0.012, fill=0.3)


def test_the_froude_number_of_a_drum():
    scene = gf.Scene.drum(**SMALL, rpm=35)
    omega = 35 * 2 * math.pi / 60
    assert scene.froude == pytest.approx(omega**2 * 0.015 / 9.81, rel=1e-6)
    ramp = gf.Scene.drum(**SMALL, rpm=35, rpm_final=70, ramp_steps=10)
    assert ramp.froude == pytest.approx(4 * scene.froude, rel=1e-9)  # the top speed counts
    assert math.isnan(gf.Scene([[0, 0, 0]], 0.0015).froude)  # no drum


def test_a_drum_above_froude_1_is_warned_noted_and_refused_by_the_features(tmp_path):
    rpm = 60 / (2 * math.pi) * math.sqrt(1.5 * 9.81 / 0.015)  # Froude 1.5 (the wall holds
    scene = gf.Scene.drum(**SMALL, rpm=rpm)  # beads against gravity all the way round)
    out = tmp_path / "fast.h5"
    with pytest.warns(CentrifugeWarning, match=r"Froude number omega\^2 R / g = 1.5 is above 1"):
        gf.simulate(scene, out, duration=0.002, snapshot_every=250, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = gf.open(out, bin_size=1.0)
    assert "Froude number" in str(ds.attrs)
    with pytest.raises(FeatureError, match=r"free_surface: the drum's Froude number .* is above 1"):
        gf.features.free_surface(ds)
    ds.close()
    # a slow drum: no warning, no refusal
    with warnings.catch_warnings():
        warnings.simplefilter("error", CentrifugeWarning)
        gf.simulate(gf.Scene.drum(**SMALL), tmp_path / "slow.h5", duration=0.001,
                    snapshot_every=250, progress=False)  # fmt: skip


@pytest.mark.parametrize(
    "kwargs, most", [(dict(), "0.59"), (dict(drum_diameter=0.03, drum_length=0.012), "0.40")]
)
def test_a_nearly_full_drum_is_refused_with_the_fill_it_holds(kwargs, most):
    with pytest.raises(SceneError, match=rf"fill 0.9\) do not fit .* holds fill <= {most}\)"):
        gf.Scene.drum(**kwargs, fill=0.9)


def test_the_fullest_small_drum_runs(tmp_path):
    scene = gf.Scene.drum(drum_diameter=0.03, drum_length=0.012, fill=0.40)
    assert scene.n_beads == 146  # of the 147 sites of the initial grid
    with warnings.catch_warnings():
        warnings.simplefilter("error", TimeStepWarning)
        res = gf.simulate(scene, tmp_path / "full.h5", duration=0.01, snapshot_every=1000,
                          progress=False)  # fmt: skip
    obs = gf.h5md.read_observables(res.path).values
    assert (obs["beads_outside_drum"] == 0).all() and np.isfinite(obs["kinetic_energy"]).all()


def test_a_nearly_empty_drum_runs_and_the_features_refuse_it(tmp_path):
    """Fill 5 % of the small drum: 18 beads, one layer deep; a valid run, no flowing layer."""
    scene = gf.Scene.drum(drum_diameter=0.03, drum_length=0.012, fill=0.05)
    assert scene.n_beads == 18
    out = tmp_path / "empty.h5"
    gf.simulate(scene, out, duration=0.15, snapshot_every=5000, progress=False)
    assert (gf.h5md.read_observables(out).values["beads_outside_drum"] == 0).all()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = gf.open(out, bin_size=1.0)
    settled = ds.isel(time=slice(ds.sizes["time"] // 2, None))
    with pytest.raises(FeatureError, match=r"free_surface: only \d occupied bin\(s\) in the bed"):
        gf.features.free_surface(settled)
    ds.close()
