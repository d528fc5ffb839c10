"""granflow.dem: the discrete-element engine (numba) for beads in a rotating drum.

Linear spring-dashpot contacts (Pournin parameters from tc, en, et), tangential spring
history with a Coulomb cap, a rotating cylindrical drum and flat walls, a periodic axis,
velocity Verlet with cell/Verlet neighbour lists, and H5MD output (``docs/h5md.rst``).

Scenes
    :class:`Scene` holds beads, materials, gravity, the periodic length, walls and the
    drum, validates itself (:class:`SceneError`) and round-trips through JSON/TOML.
    :meth:`Scene.drum` builds the reference study's drum (scaled by default: 150 mm,
    7320 beads; ``drum_diameter=0.45``: 65 880 beads); :meth:`Scene.from_run` restarts from
    a frame of an earlier run with changes (``rpm=42``); ``Drum(rpm=21, rpm_final=28,
    ramp_steps=...)`` ramps the speed linearly.
Runs
    :func:`simulate` writes the trajectory (frames at step 0, every ``snapshot_every``
    steps and at the last step, a checkpoint after each) and continues a killed run with
    ``resume=True``, bit for bit. :class:`Engine` is the integrator itself, for stepping in
    a notebook or a test.
Time step
    Default ``tc/50`` (:func:`default_dt`): restitution within 0.25 % and contact duration
    within 0.05 % of the two-body answer; refused above :func:`packing_limit` (0.4 x the
    one-contact :func:`stability_limit`, where a drum's energy conservation fails;
    ``dt_limit="contact"`` for isolated contacts) with :class:`TimeStepError`, warned
    below tc/20 (:class:`TimeStepWarning`); a run that blows up raises
    :class:`UnstableRunError`.
Contact laws
    ``Scene(..., no_tension=False)``: the linear law, exact en and tc; ``no_tension=True``:
    the normal force never pulls, damping and stiffness recalibrated so that en and tc
    are still realised.
Threads
    numba's OpenMP layer, set up when the first engine starts (nothing happens at import);
    ``threads=`` per run (``--threads``); without it numba's current thread count, or one
    thread for scenes under 2000 beads. Results are bit-identical whatever
    ``NUMBA_NUM_THREADS`` and ``threads=`` are: the pair loop is cut into a fixed number
    of chunks that is a property of the run (chosen from the bead count and kept in the
    checkpoint), not of the machine, so a run resumed on more or fewer threads continues
    bit for bit (:doc:`/h5md`, threads and machines).

Examples
--------
>>> import granflow as gf
>>> scene = gf.Scene.drum(rpm=35)          # the scaled drum: 150 mm, 3 mm beads
>>> scene.n_beads
7320
"""

from granflow.errors import TrajectoryFormatError
from granflow.h5md import TrajectoryWriter, read_checkpoint

from ._materials import GLASS, STEEL, Material
from ._scene import RANDOM_PACKING, Drum, Scene, SceneError, Wall
from ._simulate import (
    Engine,
    SimulationResult,
    TimeStepError,
    TimeStepWarning,
    UnstableRunError,
    default_dt,
    packing_limit,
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
    "UnstableRunError",
    "default_dt",
    "packing_limit",
    "stability_limit",
    "GLASS",
    "STEEL",
    "RANDOM_PACKING",
    "TrajectoryWriter",
    "TrajectoryFormatError",
    "read_checkpoint",
]
