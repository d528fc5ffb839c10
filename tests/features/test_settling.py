"""Settling series (head, departure shoulder, centre of mass) and the steady-state detector."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import xarray as xr

import granflow.features as feat
import granflow.plot as gp
from granflow.features import FeatureError

R = 0.075


def _beads(T=6, N=40, seed=0):
    """Random beads in the lower half of the drum, a few pressed onto the wall."""
    rng = np.random.default_rng(seed)
    rad = np.full(N, 0.0015)
    pos = np.empty((T, N, 3))
    for t in range(T):
        r = rng.uniform(0, R - 0.0015 - 1e-4, N)  # not touching
        th = rng.uniform(np.pi, 2 * np.pi, N)
        pos[t, :, 0], pos[t, :, 2] = r * np.cos(th), r * np.sin(th)
        pos[t, :, 1] = rng.uniform(0, 0.024, N)
        # beads 0..4 on the wall, overlapping it by 1e-5 m, at known angles
        ang = np.linspace(np.pi + 0.3, 2 * np.pi - 0.3, 5) + 0.05 * t
        pos[t, :5, 0] = (R - 0.0015 + 1e-5) * np.cos(ang)
        pos[t, :5, 2] = (R - 0.0015 + 1e-5) * np.sin(ang)
    return pos, rad


def test_settling_from_positions_definitions():
    pos, rad = _beads()
    s = feat.settling_from_positions(pos, rad, R)
    np.testing.assert_array_equal(s["head"], pos[..., 2].max(axis=1))
    np.testing.assert_array_equal(s.shoulder, pos[:, :5, 2].max(axis=1))
    np.testing.assert_allclose(s.centre_of_mass, pos.mean(axis=1), rtol=1e-14)
    assert s["head"].attrs["units"] == "m" and s.attrs["source"] == "frames"
    # mass-weighted centre of mass
    m = np.linspace(1, 2, pos.shape[1])
    s2 = feat.settling_from_positions(pos, rad, R, mass=m)
    np.testing.assert_allclose(s2.centre_of_mass, np.einsum("n,tnk->tk", m, pos) / m.sum())
    # with no bead on the wall the shoulder is NaN
    s3 = feat.settling_from_positions(pos[:, 5:], rad[5:], R)
    assert np.all(np.isnan(s3.shoulder))


def _write(path, pos, rad, *, observables=None, wall=None):
    T = pos.shape[0]
    with h5py.File(path, "w") as f:
        f.create_group("h5md").attrs["version"] = [1, 1]
        g = f.create_group("particles/beads")
        p = g.create_group("position")
        p["step"] = np.arange(T) * 100
        p["time"] = np.arange(T) * 0.1
        p["value"] = pos
        g["radius"] = rad
        g["mass"] = np.ones(len(rad))
        for name, unit in (
            ("position/time", "s"),
            ("position/value", "m"),
            ("radius", "m"),
            ("mass", "kg"),
        ):
            g[name].attrs["unit"] = unit
        f.create_group("parameters").attrs["drum_radius"] = R
        if wall is not None:
            w = f.create_group("contacts/bead_wall")
            beads, ids = wall
            w["offset"] = np.arange(T) * len(beads)
            w["count"] = np.full(T, len(beads))
            w["bead"] = np.tile(beads, T)
            w["wall"] = np.tile(ids, T)
            for name, unit in (("force", "N"), ("branch", "m")):
                w[name] = np.zeros((T * len(beads), 3))
                w[name].attrs["unit"] = unit
        if observables is not None:
            for name, value in observables.items():
                o = f.create_group(f"observables/{name}")
                o["step"] = np.arange(T) * 100
                o["time"] = np.arange(T) * 0.1
                o["value"] = value


def test_settling_from_file_frames_and_observables_agree(tmp_path):
    pos, rad = _beads()
    ref = feat.settling_from_positions(pos, rad, R)
    obs = {
        "head": ref["head"].values,
        "shoulder": ref.shoulder.values,
        "centre_of_mass": ref.centre_of_mass.values,
    }
    path = tmp_path / "run.h5"
    _write(path, pos, rad, observables=obs)
    a = feat.settling(path)
    b = feat.settling(path, source="frames")
    assert a.attrs["source"] == "observables" and b.attrs["source"] == "frames"
    for v in ("head", "shoulder", "centre_of_mass"):
        np.testing.assert_allclose(a[v], b[v], rtol=1e-14)
    np.testing.assert_array_equal(b.step, np.arange(6) * 100)


def test_settling_uses_recorded_wall_contacts(tmp_path):
    pos, rad = _beads()
    path = tmp_path / "run.h5"
    # only beads 1 and 3 recorded on the drum (-1); bead 2 on a flat wall (0)
    _write(path, pos, rad, wall=(np.array([1, 3, 2]), np.array([-1, -1, 0])))
    s = feat.settling(path)
    np.testing.assert_array_equal(s.shoulder, pos[:, [1, 3], 2].max(axis=1))


def test_settling_file_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        feat.settling(tmp_path / "missing.h5")
    pos, rad = _beads()
    path = tmp_path / "run.h5"
    _write(path, pos, rad)
    with pytest.raises(FeatureError, match="/observables lacks one of.*use source='frames'"):
        feat.settling(path, source="observables")
    with pytest.raises(FeatureError, match="source must be"):
        feat.settling(path, source="guess")


def _relaxing(tau, seed, n=400, A=0.03, sigma=5e-4, dt=0.1):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    y = 0.05 + A * np.exp(-t / tau) + sigma * rng.standard_normal(n)
    return xr.Dataset({"head": ("time", y)}, coords={"time": t})


@pytest.mark.parametrize("seed", range(5))
def test_steady_state_of_an_exponential_relaxation(seed):
    """White noise of sd sigma gives window means of sd sigma/sqrt(w); the relaxation
    A exp(-t/tau) falls below z times that at t* = tau ln(A sqrt(w) / (z sigma)). The
    detector must start within two windows of t* (the spread estimated from 20 windows
    moves t* by about tau * 0.16 = 3 frames; the window grid by up to 10)."""
    tau, A, sigma, w, z = 2.0, 0.03, 5e-4, 10, 3.0
    ss = feat.steady_state(_relaxing(tau, seed), window=w, z=z, names=["head"])
    t_star = tau * np.log(A * np.sqrt(w) / (z * sigma)) / 0.1  # frames
    assert abs(int(ss.first_frame) - t_star) <= 2 * w
    assert float(ss.first_time) == pytest.approx(0.1 * int(ss.first_frame))


def test_steady_state_of_steady_and_drifting_series():
    rng = np.random.default_rng(1)
    t = np.arange(300) * 0.1
    flat = xr.Dataset(
        {"head": ("time", 0.05 + 1e-4 * rng.standard_normal(300))}, coords={"time": t}
    )
    assert int(feat.steady_state(flat, names=["head"]).first_frame) <= 10
    const = xr.Dataset({"head": ("time", np.full(300, 0.05))}, coords={"time": t})
    assert int(feat.steady_state(const, names=["head"]).first_frame) == 0
    drift = xr.Dataset(
        {"head": ("time", 0.05 + 1e-4 * t + 1e-4 * rng.standard_normal(300))}, coords={"time": t}
    )
    with pytest.raises(FeatureError, match="'head' still drifts over the last 50% of the run"):
        feat.steady_state(drift, names=["head"])
    with pytest.raises(FeatureError, match="need at least 5 windows"):
        feat.steady_state(flat.isel(time=slice(0, 30)), names=["head"])


def test_steady_state_takes_the_latest_series_and_skips_nan():
    a = _relaxing(1.0, 0)
    b = _relaxing(3.0, 0)
    ds = xr.Dataset(
        {
            "head": a["head"],
            "shoulder": ("time", np.full(400, np.nan)),
            "centre_of_mass": (
                ("time", "i"),
                np.stack([b["head"] * 0, b["head"] * 0, b["head"]], axis=1),
            ),
        },
        coords={"time": a.time, "i": ["x", "y", "z"]},
    )
    ss = feat.steady_state(ds)
    assert list(ss.series.values) == ["head", "centre_of_mass_x", "centre_of_mass_z"]
    assert ss.attrs["skipped"] == "shoulder"
    assert int(ss.first_frame) == int(ss.series_first_frame.max())
    assert int(ss.series_first_frame[2]) > int(ss.series_first_frame[0])
    assert int(ss.series_first_frame[1]) == 0  # a constant x component is steady at once


def test_leading_nan_is_transient_later_nan_skips_the_series():
    a = _relaxing(1.0, 0)
    y = a["head"].values.copy()
    y[:37] = np.nan
    lead = feat.steady_state(
        xr.Dataset({"shoulder": ("time", y)}, coords={"time": a.time}), names=["shoulder"]
    )
    assert int(lead.first_frame) >= 37
    y = a["head"].values.copy()
    y[200] = np.nan
    ds = xr.Dataset({"shoulder": ("time", y), "head": a["head"]}, coords={"time": a.time})
    ss = feat.steady_state(ds)
    assert ss.attrs["skipped"] == "shoulder" and list(ss.series.values) == ["head"]


def test_plot_settling_marks_the_steady_start():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ds = _relaxing(2.0, 0)
    ss = feat.steady_state(ds, names=["head"])
    ax = gp.plot_settling(ds, ss)
    lines = ax.get_lines()
    np.testing.assert_array_equal(lines[0].get_ydata(), ds["head"].values)
    assert lines[-1].get_xdata()[0] == pytest.approx(float(ss.first_time))
    plt.close("all")
