"""Checks shared by the importer tests: a converted file's frame, read with plain h5py.

The raw reads are deliberate: they are an oracle independent of granflow's own reader.
"""

from __future__ import annotations

import h5py
import numpy as np

import granflow


def converted_frame(path, t: int) -> dict:
    """Per-bead force, mass, radius and position, and the contact records of frame ``t``."""
    with h5py.File(path, "r") as f:
        beads = f["particles/beads"]
        out = {
            "force": beads["force/value"][t],
            "mass": beads["mass"][:],
            "radius": beads["radius"][:],
            "position": beads["position/value"][t],
        }
        for kind in ("bead_bead", "bead_wall"):
            g = f["contacts"][kind]
            o, c = int(g["offset"][t]), int(g["count"][t])
            out[kind] = {
                k: g[k][o : o + c] for k in g if k not in ("offset", "count", "step", "time")
            }
        out["relative"] = f["observables/force_balance_relative/value"][:]
    return out


def record_virial(frame: dict) -> np.ndarray:
    """Sum of f (x) b over the frame's pair and wall records [N m]."""
    return sum(
        np.einsum("mi,mj->ij", frame[k]["force"], frame[k]["branch"])
        for k in ("bead_bead", "bead_wall")
    )


def assert_contact_virial(path, frames=None):
    """Sum over bins of sigma_c V = -sum of f (x) b over pair and wall records, each frame."""
    ds = granflow.open(path)
    total = (ds.stress_contact * ds.bin_volume).sum(("x", "z")).values
    for t in range(ds.sizes["time"]) if frames is None else frames:
        virial = record_virial(converted_frame(path, t))
        np.testing.assert_allclose(total[t], -virial, rtol=1e-9, atol=1e-12 * np.abs(virial).max())
    return ds
