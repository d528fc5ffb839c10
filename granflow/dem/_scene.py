"""The scene: beads, materials, gravity, periodic length, flat walls and the rotating drum.

A :class:`Scene` is everything a run needs except the integrator settings (dt, duration,
snapshots). It validates itself on construction (non-positive sizes, restitutions
outside (0, 1], beads that do not fit, overlapping beads, a period shorter than two beads)
and round-trips through JSON and TOML; the JSON is stored in every trajectory
(``/parameters/scene``) so that :meth:`Scene.from_run` can restart from any frame.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib
import tomllib
from collections.abc import Sequence
from typing import Any

import numpy as np

from granflow.errors import SceneError

from ._materials import GLASS, STEEL, Material

__all__ = ["Drum", "Wall", "Scene", "SceneError", "RANDOM_PACKING"]

#: Packing fraction of the settled bed used to turn a fill fraction into a bead count:
#: the reference scene's 65 863 beads of 3 mm fill 40 % of a 450 mm x 24 mm drum at 0.610.
RANDOM_PACKING = 0.61

#: Initial overlap tolerated between beads or with walls, as a fraction of the smaller
#: radius: a settled bed taken from a run overlaps by ~1e-3 R; a user's scene that
#: overlaps by more is almost certainly a mistake.
OVERLAP_TOLERANCE = 0.05


@dataclasses.dataclass(frozen=True)
class Drum:
    """A rotating cylindrical drum, axis y through x = z = 0, smooth wall.

    Parameters
    ----------
    diameter : float
        Inner diameter [m].
    rpm : float
        Rotation speed [rev min-1]. Positive rpm is a positive rotation about +y, i.e.
        clockwise when the (x, z) plane is drawn with x to the right and z up (the wall
        moves down at x > 0).
    material : Material
        Wall material; bead-drum contacts use its values (friction, en, et, tc).
    rpm_final : float, optional
        With ``ramp_steps``: the speed ramps linearly from ``rpm`` at the run's step 0 to
        ``rpm_final`` at step ``ramp_steps`` and stays there (the reference's 21 -> 28 rpm
        slip study: ``Drum(0.45, rpm=21, rpm_final=28, ramp_steps=...)``).
    ramp_steps : int
        Length of the ramp in integrator steps (0: no ramp).
    """

    diameter: float
    rpm: float = 0.0
    material: Material = STEEL
    rpm_final: float | None = None
    ramp_steps: int = 0

    def __post_init__(self):
        object.__setattr__(self, "diameter", _positive("Drum.diameter", self.diameter))
        object.__setattr__(self, "rpm", _finite("Drum.rpm", self.rpm))
        if self.rpm_final is not None:
            object.__setattr__(self, "rpm_final", _finite("Drum.rpm_final", self.rpm_final))
        if not isinstance(self.material, Material):
            raise TypeError(f"Drum.material must be a Material; got {type(self.material).__name__}")
        steps = int(self.ramp_steps)
        if steps != self.ramp_steps or steps < 0:
            raise SceneError(f"Drum.ramp_steps must be an integer >= 0; got {self.ramp_steps!r}")
        object.__setattr__(self, "ramp_steps", steps)
        if self.rpm_final is not None and steps == 0:
            raise SceneError(
                f"Drum.rpm_final={self.rpm_final!r} needs ramp_steps > 0 (the ramp length in "
                "steps); for a constant speed give rpm only"
            )

    @property
    def radius(self) -> float:
        """Inner radius [m]."""
        return 0.5 * self.diameter

    def rpm_at(self, step: int) -> float:
        """Speed [rev min-1] at an integrator step (the linear ramp)."""
        if self.rpm_final is None:
            return self.rpm
        s = min(max(step / self.ramp_steps, 0.0), 1.0)
        return self.rpm + (self.rpm_final - self.rpm) * s

    def omega_at(self, step: int) -> float:
        """Angular velocity about +y [rad s-1] at an integrator step."""
        return self.rpm_at(step) * 2.0 * math.pi / 60.0

    def to_dict(self) -> dict:
        d = {
            "diameter": self.diameter,
            "rpm": self.rpm,
            "material": self.material.to_dict(),
            "ramp_steps": self.ramp_steps,
        }
        if self.rpm_final is not None:
            d["rpm_final"] = self.rpm_final
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Drum:
        d = dict(d)
        if "material" in d:
            d["material"] = Material.from_dict(d["material"])
        return cls(**d)


@dataclasses.dataclass(frozen=True)
class Wall:
    """A static flat wall: the plane through ``point`` with unit ``normal`` pointing to the beads.

    Parameters
    ----------
    point : (3,) float
        A point of the plane [m].
    normal : (3,) float
        Normal pointing into the region the beads occupy (normalised here).
    material : Material
        Wall material; bead-wall contacts use its values.
    """

    point: tuple = (0.0, 0.0, 0.0)
    normal: tuple = (0.0, 0.0, 1.0)
    material: Material = STEEL

    def __post_init__(self):
        p = np.asarray(self.point, dtype=float)
        nrm = np.asarray(self.normal, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise SceneError(f"Wall.point must be 3 finite numbers; got {self.point!r}")
        if nrm.shape != (3,) or not np.all(np.isfinite(nrm)) or np.linalg.norm(nrm) == 0:
            raise SceneError(
                f"Wall.normal must be 3 finite numbers, not all zero; got {self.normal!r}"
            )
        nrm = nrm / np.linalg.norm(nrm)
        object.__setattr__(self, "point", tuple(float(a) for a in p))
        object.__setattr__(self, "normal", tuple(float(a) for a in nrm))
        if not isinstance(self.material, Material):
            raise TypeError(f"Wall.material must be a Material; got {type(self.material).__name__}")

    def to_dict(self) -> dict:
        return {
            "point": list(self.point),
            "normal": list(self.normal),
            "material": self.material.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Wall:
        d = dict(d)
        if "material" in d:
            d["material"] = Material.from_dict(d["material"])
        return cls(**d)


def _finite(name, value) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise SceneError(f"{name} must be a number; got {value!r}") from None
    if not math.isfinite(value):
        raise SceneError(f"{name} must be finite; got {value!r}")
    return value


def _positive(name, value) -> float:
    value = _finite(name, value)
    if value <= 0:
        raise SceneError(f"{name} must be > 0; got {value!r}")
    return value


def _array(name, value, n, default=0.0) -> np.ndarray:
    if value is None:
        return np.full((n, 3), default, dtype=np.float64)
    arr = np.array(value, dtype=np.float64)
    if arr.shape != (n, 3):
        raise SceneError(
            f"Scene {name} must have shape ({n}, 3) (one row per bead); got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise SceneError(f"Scene {name} contains NaN or infinite values")
    return arr


class Scene:
    """Beads and their surroundings: what a DEM run simulates.

    Parameters
    ----------
    positions : array_like, shape (N, 3)
        Bead centres [m].
    radii : float or array_like, shape (N,)
        Bead radii [m], > 0.
    velocities, angular_velocities : array_like, shape (N, 3), optional
        [m s-1] and [rad s-1]; zero by default.
    material : Material
        Bead material (default: the reference study's glass, density 2500 kg m-3).
    gravity : (3,) float
        [m s-2], default ``(0, 0, -9.81)``.
    period : float, optional
        Periodic length along y [m]; beads' y is taken modulo it. At least two bead
        diameters (the minimum image must be unique).
    walls : sequence of Wall
        Static flat walls.
    drum : Drum, optional
        The rotating drum (axis y at x = z = 0).
    no_tension : bool
        Clip the normal force at zero (never pulling), with the damping recalibrated so
        that the realised restitution and contact duration are still en and tc.

    Raises
    ------
    SceneError
        For an impossible scene; the message names the field and the fix.

    Examples
    --------
    >>> import numpy as np
    >>> s = Scene([[0, 0, 0], [0.0031, 0, 0]], 0.0015, velocities=[[0.1, 0, 0], [-0.1, 0, 0]],
    ...           gravity=(0, 0, 0))
    >>> s.n_beads
    2
    """

    def __init__(
        self,
        positions,
        radii,
        velocities=None,
        angular_velocities=None,
        *,
        material: Material = GLASS,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        period: float | None = None,
        walls: Sequence[Wall] = (),
        drum: Drum | None = None,
        no_tension: bool = False,
        recipe: dict | None = None,
    ):
        pos = np.array(positions, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise SceneError(f"Scene positions must have shape (N, 3); got {pos.shape}")
        n = pos.shape[0]
        if n == 0:
            raise SceneError("Scene has no beads: positions is empty; give at least one bead")
        if not np.all(np.isfinite(pos)):
            raise SceneError("Scene positions contain NaN or infinite values")
        rad = np.array(radii, dtype=np.float64)
        if rad.ndim == 0:
            rad = np.full(n, float(rad))
        if rad.shape != (n,):
            raise SceneError(f"Scene radii must be a number or have shape ({n},); got {rad.shape}")
        if not np.all(np.isfinite(rad)) or np.any(rad <= 0):
            raise SceneError(
                f"Scene radii must be > 0 m; got min {float(np.nanmin(rad))!r}: every bead needs a positive size"
            )
        if not isinstance(material, Material):
            raise TypeError(f"Scene material must be a Material; got {type(material).__name__}")
        g = np.array(gravity, dtype=np.float64)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise SceneError(f"Scene gravity must be 3 finite numbers [m s-2]; got {gravity!r}")
        if period is not None:
            period = _positive("Scene period", period)
            if period < 4.0 * rad.max():
                raise SceneError(
                    f"Scene period {period!r} m is shorter than two bead diameters "
                    f"(2 x {float(2 * rad.max())!r} m): a bead would touch two images of its "
                    "neighbour; make the period at least twice the largest bead diameter"
                )
            pos[:, 1] -= period * np.floor(pos[:, 1] / period)
        walls = tuple(walls)
        for k, wall in enumerate(walls):
            if not isinstance(wall, Wall):
                raise TypeError(f"Scene walls[{k}] must be a Wall; got {type(wall).__name__}")
        if drum is not None and not isinstance(drum, Drum):
            raise TypeError(f"Scene drum must be a Drum or None; got {type(drum).__name__}")
        self.positions = pos
        self.radii = rad
        self.velocities = _array("velocities", velocities, n)
        self.angular_velocities = _array("angular_velocities", angular_velocities, n)
        self.material = material
        self.gravity = g
        self.period = period
        self.walls = walls
        self.drum = drum
        self.no_tension = bool(no_tension)
        self.recipe = dict(recipe) if recipe else None
        for arr in (
            self.positions,
            self.radii,
            self.velocities,
            self.angular_velocities,
            self.gravity,
        ):
            arr.setflags(write=False)
        self._check_fit()

    # ------------------------------------------------------------------ properties
    @property
    def froude(self) -> float:
        """The drum's Froude number ``omega^2 R / |g|`` at its top speed (the final speed of a
        ramp); NaN without a drum or with neither speed nor gravity. Above 1 the drum's
        wall holds beads against gravity all the way round: the bed centrifuges into a
        ring (docs/stability.rst)."""
        if self.drum is None:
            return math.nan
        rpm = max(abs(self.drum.rpm), abs(self.drum.rpm_final or 0.0))
        omega2 = (rpm * 2.0 * math.pi / 60.0) ** 2
        g = float(np.linalg.norm(self.gravity))
        if omega2 == 0.0:
            return 0.0 if g > 0 else math.nan
        return omega2 * self.drum.radius / g if g > 0 else math.inf

    @property
    def n_beads(self) -> int:
        return self.positions.shape[0]

    @property
    def masses(self) -> np.ndarray:
        """Bead masses [kg] (solid spheres)."""
        return self.material.density * 4.0 / 3.0 * np.pi * self.radii**3

    @property
    def has_friction(self) -> bool:
        """Whether any contact has friction (then rotations are modelled)."""
        mus = [self.material.friction] + [w.material.friction for w in self.walls]
        if self.drum is not None:
            mus.append(self.drum.material.friction)
        return any(m > 0 for m in mus)

    def materials(self) -> list[Material]:
        """Beads' material, then the drum's (if any), then each wall's."""
        out = [self.material]
        if self.drum is not None:
            out.append(self.drum.material)
        out.extend(w.material for w in self.walls)
        return out

    # ------------------------------------------------------------------ validation
    def _check_fit(self):
        from ._neighbours import build_list

        pos, rad = self.positions, self.radii
        tol = OVERLAP_TOLERANCE
        if self.drum is not None:
            r = np.hypot(pos[:, 0], pos[:, 2])
            excess = r + rad - self.drum.radius
            bad = np.flatnonzero(excess > tol * rad)
            if bad.size:
                i = int(bad[0])
                raise SceneError(
                    f"{bad.size} bead(s) do not fit in the drum of diameter {self.drum.diameter!r} m: "
                    f"bead {i} at distance {float(r[i])!r} m from the axis with radius {float(rad[i])!r} m "
                    "crosses the wall; move the beads inside or enlarge the drum"
                )
        for k, wall in enumerate(self.walls):
            dist = (pos - np.asarray(wall.point)) @ np.asarray(wall.normal)
            bad = np.flatnonzero(dist < (1.0 - tol) * rad)
            if bad.size:
                i = int(bad[0])
                raise SceneError(
                    f"{bad.size} bead(s) do not fit on the bead side of walls[{k}]: bead {i} is at "
                    f"signed distance {float(dist[i])!r} m from it with radius {float(rad[i])!r} m; move the beads "
                    "to the side the normal points to"
                )
        if self.n_beads > 1:
            start, nbr = build_list(np.ascontiguousarray(pos), rad, 0.0, self.period or 0.0)
            if nbr.size:
                i = np.repeat(np.arange(self.n_beads), np.diff(start))
                d = pos[nbr] - pos[i]
                if self.period:
                    d[:, 1] -= self.period * np.floor(d[:, 1] / self.period + 0.5)
                gap = np.linalg.norm(d, axis=1) - rad[i] - rad[nbr]
                rel = -gap / np.minimum(rad[i], rad[nbr])
                worst = int(np.argmax(rel))
                if rel[worst] > tol:
                    raise SceneError(
                        f"{int(np.sum(rel > tol))} pair(s) of initial beads overlap by more than "
                        f"{tol:.0%} of the smaller radius: beads {int(i[worst])} and {int(nbr[worst])} "
                        f"overlap by {float(-gap[worst])!r} m; space them out (e.g. a grid of spacing "
                        "> one diameter)"
                    )

    # ------------------------------------------------------------------ factories
    @classmethod
    def drum(
        cls,
        rpm: float = 35.0,
        drum_diameter: float = 0.15,
        drum_length: float = 0.024,
        bead_diameter: float = 0.003,
        fill: float = 0.4,
        seed: int = 0,
        *,
        material: Material = GLASS,
        drum_material: Material = STEEL,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        speed: float = 0.1,
        rpm_final: float | None = None,
        ramp_steps: int = 0,
        no_tension: bool = False,
    ) -> Scene:
        """The rotating-drum scene of the reference study, scaled by default.

        Beads start on a cubic grid filling the drum from the bottom, with random velocities
        (each component normal with standard deviation ``speed``, seeded), as the reference
        did. The bead count is ``fill * V_drum * 0.61 / V_bead`` (0.61: settled packing,
        :data:`RANDOM_PACKING`): the defaults give the scaled drum of the peers benchmark
        (~7300 beads), ``drum_diameter=0.45`` the reference's 65 863.

        Parameters
        ----------
        rpm : float
            Drum speed [rev min-1].
        drum_diameter, drum_length : float
            Drum inner diameter and periodic axial length [m].
        bead_diameter : float
            [m].
        fill : float
            Fraction of the drum volume the settled bed occupies, in (0, 1).
        seed : int
            Seed of the initial velocities.
        material, drum_material : Material
            Defaults: the reference's glass beads (2500 kg m-3) and drum (Table 3.1).
        gravity : (3,) float
            [m s-2].
        speed : float
            Standard deviation of each initial velocity component [m s-1].
        rpm_final, ramp_steps :
            Optional linear speed ramp (see :class:`Drum`).
        no_tension : bool
            See :class:`Scene`.

        Examples
        --------
        >>> s = Scene.drum(rpm=35)
        >>> 7000 < s.n_beads < 7600
        True
        """
        d = _positive("drum_diameter", drum_diameter)
        length = _positive("drum_length", drum_length)
        bd = _positive("bead_diameter", bead_diameter)
        fill = _finite("fill", fill)
        if not 0 < fill < 1:
            raise SceneError(f"fill must be in (0, 1) (fraction of the drum volume); got {fill!r}")
        if bd >= d:
            raise SceneError(
                f"bead_diameter {bd!r} m does not fit in drum_diameter {d!r} m; use smaller beads"
            )
        if length < 2 * bd:
            raise SceneError(
                f"drum_length {length!r} m is shorter than two bead diameters ({2 * bd!r} m): "
                "the periodic length must be at least twice bead_diameter"
            )
        rb = 0.5 * bd
        R = 0.5 * d
        n_target = int(
            round(fill * math.pi * R * R * length * RANDOM_PACKING / (math.pi / 6 * bd**3))
        )
        n_target = max(n_target, 1)
        # cubic grid, spacing a >= 1.1 d in x and z; y spacing divides the period
        a = 1.1 * bd
        ny = max(1, int(length // a))
        ay = length / ny
        margin = 0.05 * bd
        xs = np.arange(-R + rb + margin, R - rb - margin + 1e-12, a)
        xs = xs - xs.mean()
        zs = np.arange(-R + rb + margin, R - rb - margin + 1e-12, a)
        zs = zs - zs.mean()
        X, Z = np.meshgrid(xs, zs, indexing="xy")  # rows: z
        inside = np.hypot(X, Z) + rb + margin <= R
        # fill from the bottom: sort the cross-section sites by z then x
        sx, sz = X[inside], Z[inside]
        order = np.lexsort((sx, sz))
        sx, sz = sx[order], sz[order]
        n_sites = sx.size * ny
        if n_sites < n_target:
            # the fill the grid holds (a settled bed at RANDOM_PACKING: the sites' beads)
            most = n_sites * (math.pi / 6 * bd**3) / (math.pi * R * R * length * RANDOM_PACKING)
            raise SceneError(
                f"{n_target} beads of diameter {bd!r} m (fill {fill!r}) do not fit on the initial "
                f"grid of the drum ({n_sites} sites at spacing 1.1 d; this drum holds fill <= "
                f"{math.floor(most * 100) / 100:.2f}); lower fill or bead_diameter"
            )
        ys = (np.arange(ny) + 0.5) * ay
        layers = -(-n_target // ny)
        px = np.repeat(sx[:layers], ny)[:n_target]
        pz = np.repeat(sz[:layers], ny)[:n_target]
        py = np.tile(ys, layers)[:n_target]
        pos = np.column_stack([px, py, pz])
        rng = np.random.default_rng(seed)
        vel = rng.normal(0.0, speed, size=pos.shape)
        drum = Drum(
            diameter=d, rpm=rpm, material=drum_material, rpm_final=rpm_final, ramp_steps=ramp_steps
        )
        recipe = {
            "kind": "drum",
            "rpm": rpm,
            "drum_diameter": d,
            "drum_length": length,
            "bead_diameter": bd,
            "fill": fill,
            "seed": int(seed),
            "speed": float(speed),
        }
        return cls(
            pos,
            rb,
            vel,
            None,
            material=material,
            gravity=gravity,
            period=length,
            drum=drum,
            no_tension=no_tension,
            recipe=recipe,
        )

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """The scene as plain Python data (lists, floats): the JSON/TOML form."""
        d: dict[str, Any] = {
            "format": "granflow.scene",
            "version": 1,
            "positions": self.positions.tolist(),
            "radii": self.radii.tolist(),
            "velocities": self.velocities.tolist(),
            "angular_velocities": self.angular_velocities.tolist(),
            "material": self.material.to_dict(),
            "gravity": self.gravity.tolist(),
            "walls": [w.to_dict() for w in self.walls],
            "no_tension": self.no_tension,
        }
        if self.period is not None:
            d["period"] = self.period
        if self.drum is not None:
            d["drum"] = self.drum.to_dict()
        if self.recipe:
            d["recipe"] = self.recipe
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any], *, source: str = "scene") -> Scene:
        """Rebuild a scene from :meth:`to_dict`'s form.

        A dict without beads but with a ``recipe`` table of ``kind = "drum"`` (or a
        top-level ``[drum_scene]`` table) builds :meth:`Scene.drum` from its arguments, so a
        hand-written ``scene.toml`` can be just::

            [drum_scene]
            rpm = 35
            fill = 0.4
        """
        d = dict(d)
        if "drum_scene" in d and "positions" not in d:
            kwargs = dict(d.pop("drum_scene"))
            return cls._drum_from_kwargs(kwargs, source)
        if "positions" not in d:
            recipe = d.get("recipe")
            if recipe and recipe.get("kind") == "drum":
                kwargs = {k: v for k, v in recipe.items() if k != "kind"}
                return cls._drum_from_kwargs(kwargs, source)
            raise SceneError(
                f"{source}: no 'positions' and no [drum_scene] table; expected a scene written "
                "by Scene.to_file or a [drum_scene] table of Scene.drum arguments"
            )
        d.pop("format", None)
        d.pop("version", None)
        known = {
            "positions",
            "radii",
            "velocities",
            "angular_velocities",
            "material",
            "gravity",
            "walls",
            "no_tension",
            "period",
            "drum",
            "recipe",
        }
        unknown = set(d) - known
        if unknown:
            raise SceneError(
                f"{source}: unknown scene key(s) {sorted(unknown)}; expected {sorted(known)}"
            )
        if "material" in d:
            d["material"] = Material.from_dict(d["material"])
        if "drum" in d and d["drum"] is not None:
            d["drum"] = Drum.from_dict(d["drum"])
        d["walls"] = tuple(Wall.from_dict(w) for w in d.get("walls", ()))
        positions = d.pop("positions")
        radii = d.pop("radii")
        velocities = d.pop("velocities", None)
        angular = d.pop("angular_velocities", None)
        return cls(positions, radii, velocities, angular, **d)

    @classmethod
    def _drum_from_kwargs(cls, kwargs: dict, source: str) -> Scene:
        for key in ("material", "drum_material"):
            if key in kwargs:
                kwargs[key] = Material.from_dict(kwargs[key])
        try:
            return cls.drum(**kwargs)
        except TypeError as exc:
            raise SceneError(f"{source}: bad [drum_scene] arguments: {exc}") from None

    def to_json(self) -> str:
        """The scene as JSON text (exact: floats round-trip)."""
        return json.dumps(self.to_dict())

    @classmethod
    def from_json(cls, text: str) -> Scene:
        """Rebuild a scene from :meth:`to_json`'s text."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise SceneError(f"scene JSON is not valid JSON: {exc}") from None
        return cls.from_dict(data, source="scene JSON")

    def to_file(self, path) -> pathlib.Path:
        """Write the scene to ``path`` (.toml or .json)."""
        path = pathlib.Path(path)
        suffix = path.suffix.lower()
        if suffix == ".json":
            path.write_text(self.to_json())
        elif suffix == ".toml":
            import tomli_w

            d = self.to_dict()
            if self.drum is None:
                d.pop("drum", None)
            path.write_text(tomli_w.dumps(d))
        else:
            raise SceneError(f"{path}: unknown scene file type {suffix!r}; use .toml or .json")
        return path

    @classmethod
    def from_file(cls, path) -> Scene:
        """Read a scene from a .toml or .json file (:meth:`to_file`, or a [drum_scene] table)."""
        path = pathlib.Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: scene file not found")
        suffix = path.suffix.lower()
        if suffix == ".json":
            try:
                data = json.loads(path.read_text())
            except json.JSONDecodeError as exc:
                raise SceneError(f"{path}: not valid JSON: {exc}") from None
        elif suffix == ".toml":
            try:
                data = tomllib.loads(path.read_text())
            except tomllib.TOMLDecodeError as exc:
                raise SceneError(f"{path}: not valid TOML: {exc}") from None
        else:
            raise SceneError(f"{path}: unknown scene file type {suffix!r}; use .toml or .json")
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_run(cls, path, *, frame: int = -1, **changes) -> Scene:
        """The state of one frame of an earlier run, as a new scene.

        Positions, velocities, angular velocities and radii come from the frame; everything
        else from the run's scene (``/parameters/scene``) with ``changes`` applied. A change
        is a Scene setting (``gravity``, ``period``, ``material``, ``walls``, ``drum``,
        ``no_tension``) or a Drum setting (``rpm``, ``rpm_final``, ``ramp_steps``,
        ``diameter``, ``drum_material``).

        Examples
        --------
        ``Scene.from_run("rpm35.h5", rpm=42)`` continues the 35 rpm run's last frame at 42 rpm.
        """
        from granflow.errors import MissingDataError
        from granflow.h5md import H5MDSource, layout

        path = pathlib.Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: run file not found")
        not_a_run = SceneError(
            f"{path}: not a granflow trajectory (needs {layout.SCENE} and "
            f"{layout.element_path('position')})"
        )
        try:
            src = H5MDSource(path, particle_group=layout.PARTICLE_GROUP)
        except MissingDataError:
            raise not_a_run from None
        with src:
            if src.scene_json is None:
                raise not_a_run
            text = src.scene_json
            nfr = src.n_frames
            if nfr == 0:
                raise SceneError(f"{path}: the run has no frames yet")
            t = frame if frame >= 0 else nfr + frame
            if not 0 <= t < nfr:
                raise SceneError(f"{path}: frame {frame} out of range; the run has {nfr} frames")
            state = src.read_frame(t, elements=("position", "velocity", "angular_velocity"))
            pos, vel = state["position"], state["velocity"]
            ang = state.get("angular_velocity")
            rad = src.radius
        base = json.loads(text)
        base.pop("recipe", None)
        base.update(
            positions=pos.tolist(),
            radii=rad.tolist(),
            velocities=vel.tolist(),
            angular_velocities=None if ang is None else ang.tolist(),
        )
        scene = cls.from_dict(base, source=f"{path} /parameters/scene")
        return scene.replace(**changes) if changes else scene

    def replace(self, **changes) -> Scene:
        """A copy with Scene or Drum settings changed (see :meth:`from_run`)."""
        scene_keys = {
            "positions",
            "radii",
            "velocities",
            "angular_velocities",
            "material",
            "gravity",
            "period",
            "walls",
            "drum",
            "no_tension",
        }
        drum_keys = {"rpm", "rpm_final", "ramp_steps", "diameter", "drum_material"}
        unknown = set(changes) - scene_keys - drum_keys
        if unknown:
            raise SceneError(
                f"unknown change(s) {sorted(unknown)}; expected Scene settings {sorted(scene_keys)} "
                f"or Drum settings {sorted(drum_keys)}"
            )
        kw = dict(
            positions=self.positions,
            radii=self.radii,
            velocities=self.velocities,
            angular_velocities=self.angular_velocities,
            material=self.material,
            gravity=self.gravity,
            period=self.period,
            walls=self.walls,
            drum=self.drum,
            no_tension=self.no_tension,
        )
        kw.update({k: v for k, v in changes.items() if k in scene_keys})
        dchg = {k: v for k, v in changes.items() if k in drum_keys}
        if dchg:
            if kw["drum"] is None:
                raise SceneError(f"changes {sorted(dchg)} need a drum, and the scene has none")
            if "drum_material" in dchg:
                dchg["material"] = dchg.pop("drum_material")
            kw["drum"] = dataclasses.replace(kw["drum"], **dchg)
        pos = kw.pop("positions")
        rad = kw.pop("radii")
        vel = kw.pop("velocities")
        ang = kw.pop("angular_velocities")
        return Scene(pos, rad, vel, ang, **kw)

    def __repr__(self) -> str:
        parts = [f"{self.n_beads} beads"]
        if self.drum is not None:
            parts.append(f"drum {self.drum.diameter} m at {self.drum.rpm} rpm")
        if self.period is not None:
            parts.append(f"period {self.period} m")
        if self.walls:
            parts.append(f"{len(self.walls)} wall(s)")
        return f"Scene({', '.join(parts)})"
