"""A synthetic drum-like Dataset of the contract (docs/dataset.rst), with known answers.

The bed of a drum of radius ``R`` fills the region below a free surface inclined at the
angle ``beta`` (the dynamic angle of repose). Below the equilibrium surface, a distance
``delta`` under the free surface, the bed turns with the drum as a rigid body plus a
weak pure strain (so that D, the inertial number and the friction are defined there);
above it, a flowing layer shears linearly from 0 to ``U`` down the slope. Every field is
built from these analytic velocities and a hydrostatic pressure, exactly as the contract
defines it:

* ``L`` analytic, ``D = (L + L^T)/2``, ``div v = tr D`` (0 by construction, plus noise),
* ``p = phi rho_p g depth cos(beta)``, ``I = sqrt(2)|D| d sqrt(rho_p/p)``,
* ``mu`` from Jop's law, ``tau = sqrt(2) mu p D/|D|`` rotated in the (x, z) plane by a
  known angle ``alpha`` per bin, so that the coaxiality is ``|alpha|`` and the friction
  ``|tau|_J / p`` is ``mu`` exactly,
* ``phi = phi_max - a I`` (the linear packing law),
* ``sigma = tau - p I``, split into a kinetic part ``I/(I + 0.1)`` of it and a contact rest.

Bins outside the bed have ``bead_count == 0`` and NaN fields, bins crossing the drum wall are
``inside == False``, as the contract says. Tests use the known parameters stored in
``ds.attrs["synthetic_*"]``.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

COMPONENTS = ["x", "y", "z"]

# Jop et al. (2005) constants (docs/science.rst), and a linear phi(I) law
MU1, MU2, I0 = np.tan(np.radians(20.9)), np.tan(np.radians(32.76)), 0.279
PHI_MAX, PHI_A = 0.62, 0.25


def jop(inertial):
    return MU1 + (MU2 - MU1) / (I0 / inertial + 1.0)


def _rot_y(alpha):
    """Rotation by ``alpha`` in the (x, z) plane, stacked (..., 3, 3)."""
    c, s = np.cos(alpha), np.sin(alpha)
    out = np.zeros(alpha.shape + (3, 3))
    out[..., 0, 0] = c
    out[..., 0, 2] = -s
    out[..., 2, 0] = s
    out[..., 2, 2] = c
    out[..., 1, 1] = 1.0
    return out


def drum_dataset(
    *,
    drum_radius: float = 0.075,
    bead_diameter: float = 0.003,
    bin_size: float = 2.5,
    n_time: int = 2,
    rpm: float = 35.0,
    beta_deg: float = 30.0,
    surface_offset: float = -0.012,
    delta: float = 0.021,
    flow_speed: float = 0.4,
    particle_density: float = 2500.0,
    noise: float = 0.02,
    seed: int = 0,
) -> xr.Dataset:
    """The synthetic drum Dataset (see the module docstring)."""
    rng = np.random.default_rng(seed)
    R, d = drum_radius, bead_diameter
    h = bin_size * d
    n_half = int(np.ceil(R / h))
    edges = np.arange(-n_half, n_half + 1) * h
    xc = 0.5 * (edges[1:] + edges[:-1])
    zc = xc.copy()
    X, Z = np.meshgrid(xc, zc, indexing="ij")
    corners = np.max(
        [np.hypot(X + sx * h / 2, Z + sz * h / 2) for sx in (-1, 1) for sz in (-1, 1)], axis=0
    )
    inside = corners <= R

    beta = np.radians(beta_deg)
    # free surface through (0, surface_offset) falling to +x (drum turning clockwise
    # seen from +y lifts the bed on the -x side): normal n_hat points up, t_hat downhill
    n_hat = np.array([np.sin(beta), 0.0, np.cos(beta)])
    t_hat = np.array([np.cos(beta), 0.0, -np.sin(beta)])
    r = np.stack([X, np.zeros_like(X), Z], axis=-1)
    n_coord = (r - np.array([0.0, 0.0, surface_offset])) @ n_hat  # height above surface
    bed = (n_coord < 0.0) & (np.hypot(X, Z) < R)
    layer = bed & (n_coord > -delta)
    rigid = bed & ~layer

    omega = 2.0 * np.pi * rpm / 60.0
    eps = 0.05 * omega
    rot = omega * np.array([[0, 0, 1.0], [0, 0, 0], [-1.0, 0, 0]])
    strain = eps * np.array([[0, 0, 1.0], [0, 0, 0], [1.0, 0, 0]])
    shear = (flow_speed / delta) * np.outer(t_hat, n_hat)

    shape = (n_time,) + X.shape
    L = np.full(shape + (3, 3), np.nan)
    v = np.full(shape + (3,), np.nan)
    L_rigid = rot + strain
    L_layer = shear + strain
    for t in range(n_time):
        v_rigid = r @ L_rigid.T
        v_layer = flow_speed * (1.0 + n_coord / delta)[..., None] * t_hat + r @ strain.T
        v[t][rigid] = v_rigid[rigid]
        v[t][layer] = v_layer[layer]
        L[t][rigid] = L_rigid
        L[t][layer] = L_layer
    L = L * (1.0 + noise * rng.standard_normal(L.shape))
    v = v * (1.0 + noise * rng.standard_normal(v.shape))

    D = 0.5 * (L + np.swapaxes(L, -1, -2))
    normD = np.sqrt(np.einsum("...ij,...ij->...", D, D))
    depth = np.where(bed, -n_coord, np.nan)
    g = 9.81
    phi0 = PHI_MAX
    p = phi0 * particle_density * g * np.cos(beta) * (depth + 0.25 * h)
    p = np.broadcast_to(p, shape).copy()
    with np.errstate(invalid="ignore", divide="ignore"):
        inertial = np.sqrt(2.0) * normD * d * np.sqrt(particle_density / p)
        mu = jop(inertial)
        phi = PHI_MAX - PHI_A * inertial
        tau0 = np.sqrt(2.0) * (mu * p / normD)[..., None, None] * D
    alpha = np.where(layer, 2.0, 20.0) * rng.uniform(-1, 1, shape)  # degrees
    alpha = np.radians(np.where(bed, alpha, 0.0))
    Rm = _rot_y(alpha)
    tau = Rm @ tau0 @ np.swapaxes(Rm, -1, -2)
    # deviatoric part of the in-plane rotated tensor (rotation keeps the trace)
    eye = np.eye(3)
    stress = tau - p[..., None, None] * eye
    frac = inertial / (inertial + 0.1)
    s_kin = frac[..., None, None] * stress
    s_con = stress - s_kin
    coax = np.degrees(np.abs(alpha))
    coax = np.where(bed, np.minimum(coax, 90 - coax), np.nan)
    stderr = np.abs(L) * 0.05 + 1e-3
    count = np.where(bed, rng.integers(8, 20, shape), 0)
    density = np.where(bed, phi * particle_density, 0.0)

    tdims = ("time", "x", "z")
    coords = {
        "time": ("time", np.arange(n_time) * 0.1, {"units": "s", "long_name": "time"}),
        "step": ("time", np.arange(n_time) * 10_000, {"units": "1", "long_name": "step"}),
        "x": ("x", xc, {"units": "m", "long_name": "bin centre x"}),
        "z": ("z", zc, {"units": "m", "long_name": "bin centre z"}),
        "i": ("i", COMPONENTS),
        "j": ("j", COMPONENTS),
        "inside": (("x", "z"), inside, {"long_name": "bin entirely inside the drum"}),
    }

    def var(values, dims, units, long_name):
        return xr.Variable(dims, values, {"units": units, "long_name": long_name})

    T = tdims + ("i", "j")
    ds = xr.Dataset(
        {
            "bead_count": var(count, tdims, "1", "particle centres in the bin"),
            "density": var(density, tdims, "kg m-3", "density"),
            "packing_fraction": var(phi, tdims, "1", "packing fraction"),
            "velocity": var(v, tdims + ("i",), "m s-1", "velocity"),
            "stress_kinetic": var(s_kin, T, "Pa", "kinetic stress"),
            "stress_contact": var(s_con, T, "Pa", "contact stress"),
            "stress": var(stress, T, "Pa", "stress"),
            "pressure": var(p, tdims, "Pa", "pressure"),
            "shear_stress": var(tau, T, "Pa", "shear stress"),
            "velocity_gradient": var(L, T, "s-1", "velocity gradient"),
            "velocity_gradient_stderr": var(stderr, T, "s-1", "velocity gradient standard error"),
            "strain_rate": var(D, T, "s-1", "strain rate"),
            "divergence": var(np.trace(D, axis1=-2, axis2=-1), tdims, "s-1", "divergence"),
            "shear_rate": var(np.sqrt(2.0) * normD, tdims, "s-1", "shear rate"),
            "inertial_number": var(inertial, tdims, "1", "inertial number"),
            "friction": var(mu, tdims, "1", "effective friction"),
            "coaxiality": var(coax, tdims, "degree", "coaxiality"),
        },
        coords=coords,
        attrs={
            "drum_radius": R,
            "drum_rpm": rpm,
            "bead_diameter": d,
            "particle_density": particle_density,
            "period": 8 * d,
            "gravity": np.array([0.0, 0.0, -9.81]),
            "synthetic_beta_deg": beta_deg,
            "synthetic_surface_offset": surface_offset,
            "synthetic_delta": delta,
        },
    )
    return ds


def sweep_dataset(rpms=(7, 35, 63), **kwargs) -> xr.Dataset:
    """Synthetic runs stacked on an ``rpm`` dimension (flow speed grows with rpm)."""
    runs = []
    for k, rpm in enumerate(rpms):
        runs.append(drum_dataset(rpm=rpm, flow_speed=0.1 + 0.01 * rpm, seed=k, **kwargs))
    ds = xr.concat(
        runs,
        dim=xr.DataArray(list(rpms), dims="rpm", name="rpm"),
        coords="different",
        compat="equals",
        combine_attrs="drop_conflicts",
    )
    ds["rpm"].attrs.update(units="rpm", long_name="drum speed")
    return ds
