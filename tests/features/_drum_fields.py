"""A synthetic rolling drum with a known free surface, equilibrium surface and fluxes.

Geometry (plane of rotation (x, z), drum axis at the origin, radius R): the free surface is
the plane ``n = -c`` inclined at the repose angle ``beta`` (it falls towards +x, the head is
on the -x side), with ``t = (cos b, -sin b)`` downhill and ``n = (sin b, cos b)`` up, and
(u, n) = (r.t, r.n). The bed is ``n < -c`` inside the drum.

Velocity, parallel to the free surface plus a weak normal part::

    v_t = Omega (n - n_E(u))     below the equilibrium surface (rising layer, uphill)
    v_t = gdot  (n - n_E(u))     above it (flowing layer, downhill)
    v_n = -eps Omega u           everywhere in the bed (zero on the line u = 0 only)

``v_t`` vanishes on the equilibrium surface ``n = n_E(u)``. Steady state needs the net flux
through every line u = const to vanish: ``gdot h^2 = Omega (n_E - n_wall)^2`` with ``h`` the
layer thickness, whose solution is ``h(u) = k (sqrt(R^2 - u^2) - c)``,
``k = 1 / (1 + sqrt(gdot / Omega))``: the layer thickness is a fixed fraction of the bed
depth, and the equilibrium surface

    (n + c (1 - k))^2 / (k R)^2 + u^2 / R^2 = 1

is an arc of an ellipse centred at ``(u, n) = (0, -c (1 - k))`` with semi-axes ``R`` along
the free surface and ``k R`` across it: its semi-major axis lies at the repose angle.
The centre of circulation, where ``v = 0``, is ``(0, n_E(0))``. Along the line u = 0 the
rising flux equals the falling flux, ``Omega h_u^2 / 2 = gdot h_0^2 / 2`` with
``h_u = (1 - k)(R - c)`` and ``h_0 = k (R - c)``; with the linear profile,
``<v_t> = gdot h / 2`` and ``sqrt(Q*) = sqrt(gdot / (2 d sqrt(g d))) h``: exponent m = 1.

Bins are true bin averages of a continuum of packing fraction ``phi0``, computed on
``sub`` x ``sub`` sub-points per bin: partial bins at the free surface and the wall have
the mass-weighted mean velocity of their occupied part, and a count, packing fraction and
density in proportion to it. Bins crossing the drum wall are ``inside == False``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr

G = 9.81


@dataclass
class Truth:
    R: float
    c: float
    beta: float  # rad
    k: float
    omega: float
    gdot: float
    eps: float
    d: float
    g: float = G

    @property
    def t(self):
        return np.array([np.cos(self.beta), -np.sin(self.beta)])

    @property
    def nrm(self):
        return np.array([np.sin(self.beta), np.cos(self.beta)])

    def un(self, x, z):
        x, z = np.asarray(x, float), np.asarray(z, float)
        return x * self.t[0] + z * self.t[1], x * self.nrm[0] + z * self.nrm[1]

    def xz(self, u, n):
        u, n = np.asarray(u, float), np.asarray(n, float)
        return u * self.t[0] + n * self.nrm[0], u * self.t[1] + n * self.nrm[1]

    def n_eq(self, u):
        return -self.c - self.k * (np.sqrt(np.maximum(self.R**2 - u**2, 0.0)) - self.c)

    def thickness(self, u):
        """Layer thickness normal to the free surface at u (m)."""
        return self.k * (np.sqrt(np.maximum(self.R**2 - u**2, 0.0)) - self.c)

    def flux_star(self, u):
        h = self.thickness(u)
        return self.gdot * h**2 / 2 / (self.d * np.sqrt(self.g * self.d))

    @property
    def centre(self):
        return self.xz(0.0, self.n_eq(0.0))

    @property
    def ellipse(self):
        cx, cz = self.xz(0.0, -self.c * (1 - self.k))
        return dict(
            center_x=float(cx),
            center_z=float(cz),
            semi_major=self.R,
            semi_minor=self.k * self.R,
            angle=-np.degrees(self.beta),
        )

    @property
    def h_rising(self):
        return (1 - self.k) * (self.R - self.c)

    @property
    def rising_flux(self):
        return self.omega * self.h_rising**2 / 2 / (self.d * np.sqrt(self.g * self.d))

    def velocity(self, x, z):
        """The continuum (vx, vz) at points (unmirrored frame); NaN outside the bed."""
        u, n = self.un(x, z)
        bed = (n < -self.c) & (np.hypot(x, z) < self.R)
        nE = self.n_eq(u)
        vt = np.where(n < nE, self.omega, self.gdot) * (n - nE)
        vn = -self.eps * self.omega * u
        vx = vt * self.t[0] + vn * self.nrm[0]
        vz = vt * self.t[1] + vn * self.nrm[1]
        return np.where(bed, vx, np.nan), np.where(bed, vz, np.nan)

    def local_repose_eq(self, u):
        """Angle (deg) of the equilibrium surface's tangent from the horizontal at u."""
        slope = self.k * u / np.sqrt(self.R**2 - u**2)  # dn_E/du
        return np.degrees(self.beta - np.arctan(slope))


def drum(
    *,
    drum_radius: float = 0.15,
    bead_diameter: float = 0.003,
    bin_size: float = 2.5,
    beta_deg: float = 30.0,
    offset: float = 0.16,
    ratio: float = 9.0,
    rpm: float = 35.0,
    eps: float = 0.05,
    phi0: float = 0.6,
    particle_density: float = 2500.0,
    n_time: int = 1,
    noise: float = 0.0,
    sub: int = 8,
    mirror: bool = False,
    seed: int = 0,
) -> tuple[xr.Dataset, Truth]:
    """The synthetic drum Dataset (contract of docs/dataset.rst) and its analytic truth.

    ``offset`` is the free surface's distance below the axis in drum radii, ``ratio`` is
    gdot / Omega, ``noise`` a relative velocity noise (times Omega R, per bin and time).
    ``mirror`` flips x (the drum turning the other way: head on +x).
    """
    R, d = drum_radius, bead_diameter
    h = bin_size * d
    n_half = int(np.ceil(R / h))
    edges = np.arange(-n_half, n_half + 1) * h
    xc = 0.5 * (edges[1:] + edges[:-1])
    zc = xc.copy()
    omega = 2 * np.pi * rpm / 60
    gdot = ratio * omega
    k = 1.0 / (1.0 + np.sqrt(ratio))
    tr = Truth(
        R=R, c=offset * R, beta=np.radians(beta_deg), k=k, omega=omega, gdot=gdot, eps=eps, d=d
    )

    # sub-points of every bin
    off = (np.arange(sub) + 0.5) / sub - 0.5
    X = xc[:, None, None, None] + h * off[None, None, :, None]
    Z = zc[None, :, None, None] + h * off[None, None, None, :]
    X, Z = np.broadcast_arrays(X, Z)
    xs = -X if mirror else X  # evaluate the truth in the unmirrored frame
    u, n = tr.un(xs, Z)
    bed = (n < -tr.c) & (np.hypot(X, Z) < R)
    nE = tr.n_eq(u)
    vt = np.where(n < nE, omega, gdot) * (n - nE)
    vn = -eps * omega * u
    vx = vt * tr.t[0] + vn * tr.nrm[0]
    vz = vt * tr.t[1] + vn * tr.nrm[1]
    if mirror:
        vx = -vx
    frac = bed.mean(axis=(2, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        mvx = np.where(bed, vx, 0).sum(axis=(2, 3)) / bed.sum(axis=(2, 3))
        mvz = np.where(bed, vz, 0).sum(axis=(2, 3)) / bed.sum(axis=(2, 3))
    corners = np.max(
        [
            np.hypot(xc[:, None] + sx * h / 2, zc[None, :] + sz * h / 2)
            for sx in (-1, 1)
            for sz in (-1, 1)
        ],
        axis=0,
    )
    inside = corners <= R

    period = 8 * d
    vbin = h * h * period
    n_full = phi0 * vbin / (np.pi / 6 * d**3)
    rng = np.random.default_rng(seed)
    shape = (n_time,) + frac.shape
    vel = np.zeros(shape + (3,))
    vel[..., 0] = mvx
    vel[..., 2] = mvz
    if noise:
        vel += noise * omega * R * rng.standard_normal(vel.shape)
    empty = frac == 0
    vel[:, empty] = np.nan
    count = np.broadcast_to(frac * n_full, shape).copy()
    phi = np.broadcast_to(frac * phi0, shape).copy()
    dens = phi * particle_density

    def var(values, dims, units, long_name):
        return xr.Variable(dims, values, {"units": units, "long_name": long_name})

    td = ("time", "x", "z")
    ds = xr.Dataset(
        {
            "bead_count": var(count, td, "1", "particle centres in the bin"),
            "density": var(dens, td, "kg m-3", "density"),
            "packing_fraction": var(phi, td, "1", "packing fraction"),
            "velocity": var(vel, td + ("i",), "m s-1", "velocity"),
        },
        coords={
            "time": ("time", np.arange(n_time) * 0.1, {"units": "s", "long_name": "time"}),
            "x": ("x", xc, {"units": "m", "long_name": "bin centre x"}),
            "z": ("z", zc, {"units": "m", "long_name": "bin centre z"}),
            "i": ("i", ["x", "y", "z"]),
            "inside": (("x", "z"), inside, {"long_name": "bin entirely inside the drum"}),
        },
        attrs={
            "drum_radius": R,
            "drum_rpm": rpm,
            "bead_diameter": d,
            "particle_density": particle_density,
            "period": period,
            "gravity": np.array([0.0, 0.0, -G]),
        },
    )
    return ds, tr


def static_drum(**kwargs) -> xr.Dataset:
    """The same bed at rest (velocity 0 in every occupied bin)."""
    ds, _ = drum(**kwargs)
    ds["velocity"] = ds["velocity"].where(ds["velocity"].isnull(), 0.0)
    return ds


def empty_drum(**kwargs) -> xr.Dataset:
    """No beads: count 0, velocity NaN everywhere."""
    ds, _ = drum(**kwargs)
    ds["bead_count"] = ds["bead_count"] * 0.0
    ds["packing_fraction"] = ds["packing_fraction"] * 0.0
    ds["density"] = ds["density"] * 0.0
    ds["velocity"] = ds["velocity"] * np.nan
    return ds
