"""Materials and the linear spring-dashpot contact coefficients (Pournin et al. 2001).

A contact between bodies 1 and 2 is a linear spring-dashpot in the normal and tangential
directions. Its stiffness and damping follow from the contact duration ``tc`` and the
restitutions ``en``, ``et`` (:doc:`/science`, the contact model)::

    kn = m_eff (pi^2 + ln^2 en) / tc^2      gamma_n = -2 m_eff ln(en) / tc
    kt = m_t   (pi^2 + ln^2 et) / tc^2      gamma_t = -2 m_t   ln(et) / tc

with ``m_eff = m1 m2 / (m1 + m2)`` (a wall: ``m_eff = m1``) and, for solid spheres,
``m_t = 1 / (1/m_eff + R1^2/I1 + R2^2/I2) = 2/7 m_eff`` (a wall: ``2/7 m1``). Both scale
with the effective mass, so the kernels carry the mass-free factors ``kn/m_eff`` [s-2],
``gamma_n/m_eff`` [s-1], ``kt/m_t``, ``gamma_t/m_t`` and the Coulomb coefficient ``mu``
of each *contact type* (bead-bead, bead-drum, bead-wall k) and multiply by the masses of
the pair inside the contact loop.

The no-tension rule (``normal force = max(0, kn xi + gamma_n dxi/dt)``) changes the
two-body answer: the beads separate when the force reaches zero, before the overlap does.
:func:`no_tension_factors` recalibrates the damping ratio by a one-off root find so that
the realised restitution is still ``en``, and the stiffness so that the realised contact
duration (time of geometric overlap) is still ``tc``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import brentq

__all__ = ["Material", "contact_factors", "no_tension_factors", "two_body_no_tension"]


@dataclasses.dataclass(frozen=True)
class Material:
    """A bead or wall material of the linear spring-dashpot contact law.

    Parameters
    ----------
    density : float
        Bulk density [kg m-3] (beads; a wall's density is not used).
    friction : float
        Coulomb friction coefficient mu [1], >= 0. For a contact between two materials the
        pair values are those of the wall (bead-drum, bead-wall) or of the beads.
    restitution_normal : float
        Normal restitution en in (0, 1].
    restitution_tangential : float
        Tangential restitution et in (0, 1].
    contact_duration : float
        Contact duration tc [s], > 0.

    Examples
    --------
    >>> glass = Material(density=2500, friction=0.5, restitution_normal=0.56,
    ...                  restitution_tangential=0.46, contact_duration=1e-4)
    >>> round(glass.contact_duration * 1e6)
    100
    """

    density: float
    friction: float
    restitution_normal: float
    restitution_tangential: float
    contact_duration: float

    def __post_init__(self):
        for name in (
            "density",
            "friction",
            "restitution_normal",
            "restitution_tangential",
            "contact_duration",
        ):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise TypeError(f"Material.{name} must be a number; got {value!r}") from None
            if not math.isfinite(value):
                raise ValueError(f"Material.{name} must be finite; got {value!r}")
            object.__setattr__(self, name, value)
        if self.density <= 0:
            raise ValueError(f"Material.density must be > 0 kg m-3; got {self.density!r}")
        if self.friction < 0:
            raise ValueError(f"Material.friction must be >= 0; got {self.friction!r}")
        for name in ("restitution_normal", "restitution_tangential"):
            value = getattr(self, name)
            if not 0 < value <= 1:
                raise ValueError(
                    f"Material.{name} must be in (0, 1]; got {value!r} "
                    "(1 is elastic, values near 0 are very dissipative)"
                )
        if self.contact_duration <= 0:
            raise ValueError(
                f"Material.contact_duration must be > 0 s; got {self.contact_duration!r}"
            )

    def to_dict(self) -> dict:
        """The material as a plain dict (the JSON/TOML form)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Material:
        """Build a material from :meth:`to_dict`'s form; unknown keys are an error."""
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - fields
        if unknown:
            raise ValueError(
                f"unknown Material key(s) {sorted(unknown)}; expected {sorted(fields)}"
            )
        return cls(**data)


#: The reference study's glass beads (docs/science.rst, Table 3.1; density 2500 kg/m3 assumed).
GLASS = Material(
    density=2500.0,
    friction=0.5,
    restitution_normal=0.56,
    restitution_tangential=0.46,
    contact_duration=1e-4,
)
#: The reference study's drum wall (Table 3.1); density is not used for walls.
STEEL = Material(
    density=7800.0,
    friction=0.95,
    restitution_normal=0.46,
    restitution_tangential=0.46,
    contact_duration=1e-4,
)


def _linear(e: float, tc: float) -> tuple[float, float]:
    """(k/m, gamma/m) of the linear spring-dashpot with restitution e and duration tc."""
    ln = math.log(e)
    return (math.pi**2 + ln * ln) / tc**2, -2.0 * ln / tc


def two_body_no_tension(zeta: float) -> tuple[float, float]:
    """Restitution and dimensionless overlap duration of the no-tension linear law.

    The overlap obeys ``xi'' + 2 zeta w0 xi' + w0^2 xi = 0`` while the normal force
    ``w0^2 xi + 2 zeta w0 xi'`` is positive; once it reaches zero the bodies fly apart at
    constant relative speed until the overlap closes.

    Parameters
    ----------
    zeta : float
        Damping ratio in [0, 1).

    Returns
    -------
    e : float
        Realised restitution (rebound / impact speed).
    w0_t : float
        Duration of geometric overlap times w0 (dimensionless).
    """
    if zeta == 0.0:
        return 1.0, math.pi
    wd = math.sqrt(1.0 - zeta * zeta)  # in units of w0

    # xi(t) = e^{-zeta t} sin(wd t) / wd ; xi'(t) = e^{-zeta t} (cos(wd t) - zeta/wd sin(wd t))
    def force(t):
        s, c = math.sin(wd * t), math.cos(wd * t)
        xi = s / wd
        dxi = c - zeta / wd * s
        return xi + 2.0 * zeta * dxi  # times e^{-zeta t}, same sign

    # The force is positive at t=0+ and negative at the end of the free overlap (t = pi/wd).
    t_star = brentq(force, 1e-12, math.pi / wd, xtol=1e-15, rtol=1e-15, maxiter=200)
    decay = math.exp(-zeta * t_star)
    xi = decay * math.sin(wd * t_star) / wd
    dxi = decay * (math.cos(wd * t_star) - zeta / wd * math.sin(wd * t_star))
    e = -dxi
    return e, t_star + xi / e


def no_tension_factors(e: float, tc: float) -> tuple[float, float]:
    """(k/m, gamma/m) so that the no-tension linear law realises restitution e and duration tc.

    A one-off root find of the damping ratio (:func:`two_body_no_tension`), then the
    natural frequency that makes the overlap last ``tc``.

    Raises
    ------
    ValueError
        When ``e`` is below what an underdamped no-tension contact can realise.
    """
    if e >= 1.0:
        return (math.pi / tc) ** 2, 0.0
    zmax = 1.0 - 1e-9
    e_min = two_body_no_tension(zmax)[0]
    if e <= e_min:
        raise ValueError(
            f"restitution {e!r} is below {e_min:.3f}, the lowest an underdamped no-tension "
            "contact realises; use the linear law (no_tension=False) or a larger restitution"
        )
    zeta = brentq(lambda z: two_body_no_tension(z)[0] - e, 0.0, zmax, xtol=1e-14, rtol=1e-14)
    w0 = two_body_no_tension(zeta)[1] / tc
    return w0 * w0, 2.0 * zeta * w0


def contact_factors(bead: Material, other: Material | None, *, no_tension: bool) -> np.ndarray:
    """Mass-free coefficients of one contact type, as the kernels take them.

    Parameters
    ----------
    bead : Material
        The bead material.
    other : Material or None
        The wall (drum or flat wall) material, whose pair values are used; None for
        bead-bead contacts.
    no_tension : bool
        Whether the normal force is clipped at zero (damping recalibrated).

    Returns
    -------
    numpy.ndarray, shape (5,)
        ``kn/m_eff`` [s-2], ``gamma_n/m_eff`` [s-1], ``kt/m_t`` [s-2], ``gamma_t/m_t`` [s-1],
        ``mu`` [1].
    """
    mat = bead if other is None else other
    tc = mat.contact_duration
    if no_tension:
        kn, gn = no_tension_factors(mat.restitution_normal, tc)
    else:
        kn, gn = _linear(mat.restitution_normal, tc)
    kt, gt = _linear(mat.restitution_tangential, tc)
    return np.array([kn, gn, kt, gt, mat.friction], dtype=np.float64)
