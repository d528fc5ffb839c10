"""granflow.dem: the discrete-element engine (numba) for beads in a rotating drum.

Linear spring-dashpot contacts (Pournin parameters from tc, en, et), tangential spring
history with a Coulomb cap, a rotating cylindrical drum and flat walls, a periodic axis,
velocity Verlet with cell/Verlet neighbour lists, and H5MD output (``docs/h5md.rst``).

Examples
--------
>>> import granflow as gf
>>> scene = gf.Scene.drum(rpm=35)          # the scaled drum: 150 mm, 3 mm beads, ~7300 beads
>>> scene.n_beads > 7000
True
"""

from ._materials import GLASS, STEEL, Material
from ._scene import RANDOM_PACKING, Drum, Scene, SceneError, Wall
from ._simulate import (
    Engine,
    SimulationResult,
    TimeStepError,
    TimeStepWarning,
    default_dt,
    simulate,
    stability_limit,
)

__all__ = [
    "Material",
    "Drum",
    "Wall",
    "Scene",
    "simulate",
    "Engine",
    "SimulationResult",
    "SceneError",
    "TimeStepError",
    "TimeStepWarning",
    "default_dt",
    "stability_limit",
    "GLASS",
    "STEEL",
    "RANDOM_PACKING",
]
