"""Synthetic contract Datasets built from known μ(I) and φ(I) laws (laws-engineer fixtures).

Import from the test modules (``from _law_data import law_dataset``); no conftest, so the
flow-features engineer's fixtures stay separate.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from granflow.laws import evaluate

AX = ["x", "y", "z"]

FRICTION_TRUE = {
    "linear": {"mu_min": 0.30, "b": 1.20},
    "jop": {"mu1": 0.38, "mu2": 0.64, "I0": 0.279},
    "loglinear": {"c": 0.59, "d": 0.020, "e": 1.19},
}
PACKING_TRUE = {
    "linear": {"phi_max": 0.607, "a": 0.20},
    "power": {"phi_max": 0.61, "b": 0.11, "c": 0.55},
    "exponential": {"phi_max": 0.613, "d": 0.191, "f": 0.563},
}


def rot_xz(phi):
    """Rotation matrices by phi [rad] in the (x, z) plane, from +x towards +z."""
    c, s = np.cos(phi), np.sin(phi)
    R = np.zeros(np.shape(phi) + (3, 3))
    R[..., 0, 0], R[..., 0, 2], R[..., 2, 0], R[..., 2, 2] = c, -s, s, c
    R[..., 1, 1] = 1.0
    return R


def law_dataset(
    seed: int = 0,
    *,
    friction_law: str = "jop",
    packing_law: str = "power",
    nt: int = 3,
    nx: int = 12,
    nz: int = 10,
    I_range=(1e-5, 1.0),
    mu_noise: float = 0.0,
    phi_noise: float = 0.0,
    misalign_deg: float = 0.0,
    compressible: float = 0.0,
    d: float = 0.003,
    rho_p: float = 2500.0,
) -> xr.Dataset:
    """A Dataset of the contract whose τ obeys a μ(I) law exactly (up to noise/misalignment).

    Each bin gets a random strain rate D (a pure shear in (x, z) at a random angle, plus
    ``compressible`` × |D| of isotropic expansion, plus a small yy part), a pressure p, and
    I = sqrt2 |D| d sqrt(rho_p / p) -- the contract's definition -- with |D| chosen so that
    I is log-uniform over ``I_range``. Then τ = sqrt2 μ(I) (1 + noise) p D_dir/|D_dir|
    rotated by a random angle in [0, ``misalign_deg``] (coaxiality θ = that angle).
    ``friction`` = |τ|_J / p, ``packing_fraction`` = φ(I) + noise.

    A bin keeps its flow state (I, p, D) in every entry of ``time``, as a steady flow seen
    in ``nt`` windows does (the fits average each bin over its windows); the noise, the
    misalignment and the count change from window to window.
    """
    rng = np.random.default_rng(seed)
    shape = (nt, nx, nz)
    I = 10.0 ** rng.uniform(np.log10(I_range[0]), np.log10(I_range[1]), shape)
    p = rng.uniform(50.0, 2000.0, shape)  # Pa
    nD = I * np.sqrt(p / rho_p) / (np.sqrt(2.0) * d)  # |D| giving that I
    alpha = rng.uniform(-np.pi / 2, np.pi / 2, shape)
    R = rot_xz(alpha)
    base = np.zeros(shape + (3, 3))
    base[..., 0, 0], base[..., 2, 2] = 1.0, -1.0
    base[..., 1, 1] = rng.uniform(-0.05, 0.05, shape)
    # the state of window 0 in every window (drawn as before, so window 0 is unchanged)
    I, p, nD = (np.broadcast_to(a[:1], shape).copy() for a in (I, p, nD))
    R = np.broadcast_to(R[:1], R.shape).copy()
    base = np.broadcast_to(base[:1], base.shape).copy()
    shear = R @ base @ np.swapaxes(R, -1, -2)
    shear = shear + compressible * np.linalg.norm(shear, axis=(-2, -1))[..., None, None] * np.eye(3)
    Dt = shear / np.linalg.norm(shear, axis=(-2, -1))[..., None, None] * nD[..., None, None]
    mu = evaluate(friction_law, I, FRICTION_TRUE[friction_law]) + mu_noise * rng.normal(size=shape)
    beta = np.radians(rng.uniform(0.0, misalign_deg, shape)) if misalign_deg else np.zeros(shape)
    Rb = rot_xz(beta)
    direction = Dt / nD[..., None, None]
    tau = np.sqrt(2.0) * (mu * p)[..., None, None] * (Rb @ direction @ np.swapaxes(Rb, -1, -2))
    phi = evaluate(
        packing_law, I, PACKING_TRUE[packing_law], kind="packing"
    ) + phi_noise * rng.normal(size=shape)
    x = (np.arange(nx) - nx / 2 + 0.5) * 2.5 * d
    z = (np.arange(nz) - nz / 2 + 0.5) * 2.5 * d
    inside = np.hypot(*np.meshgrid(x, z, indexing="ij")) < 0.45 * nx * 2.5 * d
    count = rng.integers(0, 60, shape)
    dims = ("time", "x", "z")
    tdims = dims + ("i", "j")
    friction = np.sqrt(np.sum(tau**2, axis=(-2, -1)) / 2.0) / p
    ds = xr.Dataset(
        {
            "bead_count": (dims, count, {"units": "1", "long_name": "particle centres in the bin"}),
            "pressure": (dims, p, {"units": "Pa", "long_name": "pressure"}),
            "strain_rate": (tdims, Dt, {"units": "s-1", "long_name": "strain rate"}),
            "shear_stress": (tdims, tau, {"units": "Pa", "long_name": "shear stress"}),
            "inertial_number": (dims, I, {"units": "1", "long_name": "inertial number"}),
            "friction": (
                dims,
                friction,
                {"units": "1", "long_name": "effective friction |tau|_J / p"},
            ),
            "packing_fraction": (dims, phi, {"units": "1", "long_name": "packing fraction"}),
            "coaxiality": (dims, np.degrees(beta), {"units": "degree", "long_name": "coaxiality"}),
        },
        coords={
            "time": np.arange(nt) * 0.1,
            "x": x,
            "z": z,
            "i": AX,
            "j": AX,
            "inside": (("x", "z"), inside),
        },
        attrs={"bead_diameter": d, "bead_density": rho_p},
    )
    return ds
