"""Synthetic H5MD trajectories in the layout of docs/h5md.rst, written with plain h5py.

Independent of granflow's own writer (granflow/h5md/writer.py) on purpose: the readers are
tested against the documented layout, not against another piece of granflow code. The
scenes have analytic continuum fields (uniform flow, simple shear, rigid rotation, a known
contact force network).
"""

from __future__ import annotations

import json

import h5py
import numpy as np


def _series(
    group: h5py.Group,
    name: str,
    value: np.ndarray,
    step,
    time,
    unit: str | None,
    *,
    link_from: h5py.Group | None = None,
    extra_rows: int = 0,
):
    """An H5MD time-dependent element; ``extra_rows`` appends a partial (garbage) frame."""
    g = group.create_group(name)
    if link_from is not None:
        g["step"] = link_from["step"]  # hard links, as the layout says
        g["time"] = link_from["time"]
    else:
        g.create_dataset("step", data=np.asarray(step, dtype=np.int64), maxshape=(None,))
        g.create_dataset("time", data=np.asarray(time, dtype=np.float64), maxshape=(None,))
        g["time"].attrs["unit"] = "s"
    value = np.asarray(value, dtype=np.float64)
    if extra_rows:
        pad = np.full((extra_rows,) + value.shape[1:], 7.7e7)  # a half-written frame
        value = np.concatenate([value, pad])
    chunks = (1,) + value.shape[1:] if value.size else None
    d = g.create_dataset("value", data=value, chunks=chunks, maxshape=(None,) + value.shape[1:])
    if unit is not None:
        d.attrs["unit"] = unit
    return g


def write_trajectory(
    path,
    position,
    velocity,
    radius,
    mass,
    *,
    time=None,
    step=None,
    force=None,
    contacts=None,
    wall_contacts=None,
    parameters=None,
    box_edges=None,
    boundary=("none", "periodic", "none"),
    observables=None,
    species=None,
    partial_frame=False,
):
    """Write a trajectory in granflow's H5MD layout.

    Parameters
    ----------
    position, velocity : (T, N, 3) arrays [m], [m s-1]
    radius, mass : (N,) arrays [m], [kg]
    time, step : (T,) arrays, default ``0.01 * t`` and ``100 * t``
    force : (T, N, 3), optional
    contacts : list of T tuples (pairs (M, 2), force (M, 3), branch (M, 3)), optional
    wall_contacts : list of T tuples (bead (K,), wall (K,), force (K, 3), branch (K, 3))
    parameters : dict of /parameters attributes
    box_edges : (T, 3) or (3,), default from the data extent
    partial_frame : append a half-written frame to every value (a killed run)
    """
    position = np.asarray(position, dtype=np.float64)
    T, N, _ = position.shape
    time = 0.01 * np.arange(T) if time is None else np.asarray(time)
    step = 100 * np.arange(T) if step is None else np.asarray(step)
    extra = 1 if partial_frame else 0
    with h5py.File(path, "w") as f:
        h = f.create_group("h5md")
        h.attrs["version"] = np.array([1, 1])
        h.create_group("author").attrs["name"] = "tests/readers/synthetic.py"
        c = h.create_group("creator")
        c.attrs["name"] = "granflow-tests"
        c.attrs["version"] = "0"
        m = h.create_group("modules")
        u = m.create_group("units")
        u.attrs["version"] = np.array([1, 0])
        u.attrs["system"] = "SI"
        m.create_group("granflow").attrs["version"] = np.array([1, 0])

        beads = f.create_group("particles/beads")
        pos = _series(beads, "position", position, step, time, "m", extra_rows=extra)
        _series(beads, "velocity", velocity, None, None, "m s-1", link_from=pos, extra_rows=extra)
        if force is not None:
            _series(beads, "force", force, None, None, "N", link_from=pos, extra_rows=extra)
        box = beads.create_group("box")
        box.attrs["dimension"] = 3
        box.attrs["boundary"] = np.array(boundary, dtype="S8")
        if box_edges is None:
            ext = position.max(axis=1) - position.min(axis=1)
            box_edges = ext
        box_edges = np.broadcast_to(np.asarray(box_edges, dtype=np.float64), (T, 3))
        _series(box, "edges", box_edges, None, None, "m", link_from=pos, extra_rows=extra)
        beads.create_dataset("radius", data=np.asarray(radius, dtype=np.float64)).attrs["unit"] = (
            "m"
        )
        beads.create_dataset("mass", data=np.asarray(mass, dtype=np.float64)).attrs["unit"] = "kg"
        beads.create_dataset(
            "species",
            data=np.zeros(N, np.int32) if species is None else np.asarray(species, np.int32),
        )

        if contacts is not None:
            _ragged(
                f,
                "contacts/bead_bead",
                step,
                time,
                contacts,
                (
                    ("pairs", np.int32, None),
                    ("force", np.float64, "N"),
                    ("branch", np.float64, "m"),
                ),
                widths=(2, 3, 3),
            )
        if wall_contacts is not None:
            _ragged(
                f,
                "contacts/bead_wall",
                step,
                time,
                wall_contacts,
                (
                    ("bead", np.int32, None),
                    ("wall", np.int32, None),
                    ("force", np.float64, "N"),
                    ("branch", np.float64, "m"),
                ),
                widths=(None, None, 3, 3),
            )

        obs = f.create_group("observables")
        for name, val in (observables or {}).items():
            g = obs.create_group(name)
            g["step"] = pos["step"]
            g["time"] = pos["time"]
            g.create_dataset("value", data=np.asarray(val))

        p = f.create_group("parameters")
        for key, val in (parameters or {}).items():
            p.attrs[key] = val
        p.create_dataset("scene", data=json.dumps({"synthetic": True}))
    return path


def _ragged(f, name, step, time, frames, fields, widths):
    g = f.create_group(name)
    g.create_dataset("step", data=np.asarray(step, dtype=np.int64))
    g.create_dataset("time", data=np.asarray(time, dtype=np.float64)).attrs["unit"] = "s"
    counts = np.array([len(fr[0]) for fr in frames], dtype=np.int64)
    g.create_dataset("offset", data=np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64))
    g.create_dataset("count", data=counts)
    for k, ((fname, dtype, unit), w) in enumerate(zip(fields, widths)):
        shape = (0,) if w is None else (0, w)
        parts = [np.asarray(fr[k], dtype=dtype).reshape((-1,) + shape[1:]) for fr in frames]
        data = np.concatenate(parts) if parts else np.empty(shape, dtype)
        d = g.create_dataset(fname, data=data, maxshape=(None,) + data.shape[1:])
        if unit is not None:
            d.attrs["unit"] = unit


# -- scenes with analytic answers ------------------------------------------------------

DRUM_RADIUS = 0.05
PERIOD = 0.012
DIAMETER = 0.003
DENSITY = 2500.0


def drum_parameters(**extra) -> dict:
    p = {
        "granflow_version": "synthetic",
        "bead_diameter": DIAMETER,
        "particle_density": DENSITY,
        "period": PERIOD,
        "drum_radius": DRUM_RADIUS,
        "drum_rpm": 10.0,
        "gravity": np.array([0.0, 0.0, -9.81]),
        "dt": 1e-6,
    }
    p.update(extra)
    return p


def random_beads(rng, n, *, half_width=0.02, diameter=DIAMETER, density=DENSITY):
    """N bead centres uniform in a square |x|, |z| < half_width, y in [0, PERIOD)."""
    pos = np.empty((n, 3))
    pos[:, 0] = rng.uniform(-half_width, half_width, n)
    pos[:, 1] = rng.uniform(0.0, PERIOD, n)
    pos[:, 2] = rng.uniform(-half_width, half_width, n)
    radius = np.full(n, diameter / 2)
    mass = density * np.pi / 6 * diameter**3 * np.ones(n)
    return pos, radius, mass


def linear_flow_trajectory(
    path, *, n_frames=3, n=400, gradient=None, drift=(0.0, 0.0, 0.0), seed=0, **kwargs
):
    """Beads with ``v = drift + gradient @ x`` exactly (uniform flow, shear, rotation).

    Returns the path; the analytic fields are: velocity gradient = ``gradient``, mean
    velocity in a bin = drift + gradient @ (bin mean position), kinetic stress of a bin
    = -sum m (v - v_bin)(v - v_bin)^T / V.
    """
    rng = np.random.default_rng(seed)
    grad = np.zeros((3, 3)) if gradient is None else np.asarray(gradient, dtype=np.float64)
    positions, velocities = [], []
    for _ in range(n_frames):
        pos, radius, mass = random_beads(rng, n)
        positions.append(pos)
        velocities.append(np.asarray(drift) + pos @ grad.T)
    return write_trajectory(
        path,
        np.array(positions),
        np.array(velocities),
        radius,
        mass,
        parameters=drum_parameters(),
        box_edges=(2 * DRUM_RADIUS, PERIOD, 2 * DRUM_RADIUS),
        **kwargs,
    )
