"""The physics options of the drum scene that ``granflow study physics`` compares.

Each model is the study's drum (:func:`granflow.Scene.drum`, glass beads and a steel
wall, both with the cell's contact duration tc) with one option changed:

* ``reference``: the default scene; the linear spring-dashpot normal law (it may pull
  during separation), bead-bead friction μ = 0.5, bead-wall friction μ = 0.95.
* ``no_tension``: the normal force clipped at zero, its damping recalibrated so that
  en and tc are still realised (``Scene(no_tension=True)``).
* ``frictionless``: μ = 0 for the beads and the drum wall. The scene has no friction
  (:attr:`granflow.Scene.has_friction` is false), so the engine integrates no rotations,
  keeps no tangential history and writes no angular velocities; the smooth wall can
  exert no torque about the drum axis, so the drum cannot lift the bed.
* ``frictionless_beads``: bead-bead μ = 0, the wall frictional (0.95). Rotations are
  still integrated (the wall's tangential force spins the beads touching it), but the
  bead-bead contacts take the frictionless pair kernel (no tangential spring, no pair
  torque, no pair history).
* ``frictionless_wall``: the drum wall μ = 0, bead-bead μ = 0.5. A smooth circular wall
  pushes along the radius only, so it exerts no torque about the drum axis either: the
  drum turns under a bed it cannot lift.
"""

from __future__ import annotations

import dataclasses

__all__ = ["MODELS", "model_options"]

#: model name -> one-line description (the order of the study's ``model`` dimension)
MODELS: dict[str, str] = {
    "reference": "linear normal law; bead mu 0.5, wall mu 0.95",
    "no_tension": "normal force clipped at zero (no tension); otherwise the reference",
    "frictionless": "bead and wall mu 0: no rotations, no tangential history",
    "frictionless_beads": "bead-bead mu 0, wall mu 0.95 (rotations from the wall only)",
    "frictionless_wall": "wall mu 0, bead mu 0.5",
}


def model_options(model: str, material, drum_material) -> dict:
    """The :func:`granflow.Scene.drum` keywords of one model.

    Parameters
    ----------
    model : str
        A key of :data:`MODELS`.
    material, drum_material : granflow.dem.Material
        The reference's bead and wall materials (with the cell's tc).

    Returns
    -------
    dict
        ``material``, ``drum_material`` and ``no_tension``.

    Raises
    ------
    KeyError
        For a model not in :data:`MODELS`; the message lists them.
    """
    if model not in MODELS:
        raise KeyError(f"model {model!r} is not one of {list(MODELS)}")
    bead, wall, no_tension = material, drum_material, False
    if model == "no_tension":
        no_tension = True
    elif model == "frictionless":
        bead = dataclasses.replace(bead, friction=0.0)
        wall = dataclasses.replace(wall, friction=0.0)
    elif model == "frictionless_beads":
        bead = dataclasses.replace(bead, friction=0.0)
    elif model == "frictionless_wall":
        wall = dataclasses.replace(wall, friction=0.0)
    return {"material": bead, "drum_material": wall, "no_tension": no_tension}
