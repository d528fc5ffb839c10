"""Studies of granflow's own engine: what a faster run costs the science.

:func:`accuracy` runs the matrix of contact durations tc, time steps dt = tc / dt_ratio,
seeds and drum sizes D/d on the rotating drum (on dask.distributed, resumable) and
measures, per run, the outcomes a researcher publishes (repose angles, flowing layer,
μ(I) and φ(I) parameters, coordination, overlaps, settling time) and the cost (CPU
seconds per simulated second). :func:`error_in_noise` compares each cell with the
reference (stiffest tc, smallest dt) in units of the seed-to-seed noise;
:func:`plot_pareto` draws cost against error; :func:`format_table` prints it.
:func:`physics` runs one cell of it with each physics option of :data:`MODELS`
(no-tension, frictionless beads and wall, frictionless beads, frictionless wall) and
:func:`physics_error` compares each with the reference scene in the same units.
See :doc:`/accuracy`.
"""

from ._accuracy import (
    DEFAULT_DT_RATIO,
    DEFAULT_TC,
    MANIFEST,
    RESULTS,
    AccuracyRun,
    StudyError,
    accuracy,
    plan_accuracy,
)
from ._cli import add_parser
from ._error import error_in_noise, speedup
from ._models import MODELS, model_options
from ._outcomes import INTERVALS, OUTCOMES, analyse_run
from ._physics import (
    PHYSICS_MANIFEST,
    PHYSICS_OUTCOMES,
    PHYSICS_RESULTS,
    bed_rotation,
    physics,
    physics_error,
    plan_physics,
)
from ._plot import plot_pareto
from ._table import format_physics_table, format_table

__all__ = [
    "accuracy",
    "plan_accuracy",
    "physics",
    "plan_physics",
    "physics_error",
    "bed_rotation",
    "MODELS",
    "model_options",
    "PHYSICS_OUTCOMES",
    "PHYSICS_RESULTS",
    "PHYSICS_MANIFEST",
    "AccuracyRun",
    "analyse_run",
    "error_in_noise",
    "speedup",
    "plot_pareto",
    "format_table",
    "format_physics_table",
    "OUTCOMES",
    "INTERVALS",
    "RESULTS",
    "MANIFEST",
    "DEFAULT_TC",
    "DEFAULT_DT_RATIO",
    "StudyError",
    "add_parser",
]
