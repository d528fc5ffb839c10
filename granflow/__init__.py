"""granflow: dense granular flow in a rotating drum, from DEM to the mu(I) rheology.

The top level re-exports the names a notebook needs::

    import granflow as gf
    scene = gf.Scene.drum(rpm=35)
    gf.simulate(scene, "run.h5", duration=1.0)
    ds = gf.open("run.h5")
    gf.laws.fit_friction(gf.fields.pool(ds, time=10), law="jop")

Subpackages and names are imported on first use, so ``import granflow`` is cheap and a
command that only reads files never compiles the DEM kernels. ``granflow.open`` and
``granflow.open_sweep`` also import :mod:`granflow.plot`, so that the Datasets they return
have the ``ds.granflow`` plotting accessor (``granflow.readers.open`` does not: the
readers sit below the plots).
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_SUBPACKAGES = (
    "errors",
    "h5md",
    "dem",
    "readers",
    "fields",
    "laws",
    "features",
    "plot",
    "sweep",
    "report",
    "data",
)

# name -> module that defines it
_NAMES = {
    "Material": "granflow.dem",
    "Drum": "granflow.dem",
    "Wall": "granflow.dem",
    "Scene": "granflow.dem",
    "simulate": "granflow.dem",
    "open": "granflow.readers",
    "open_sweep": "granflow.readers",
}

# names whose Datasets a notebook plots through the ds.granflow accessor
_WITH_ACCESSOR = ("open", "open_sweep")

__all__ = ["__version__", *_SUBPACKAGES, *_NAMES]


def __getattr__(name: str):
    if name in _SUBPACKAGES:
        return importlib.import_module(f"granflow.{name}")
    if name in _NAMES:
        if name in _WITH_ACCESSOR:
            importlib.import_module("granflow.plot")  # registers ds.granflow (no matplotlib)
        return getattr(importlib.import_module(_NAMES[name]), name)
    raise AttributeError(f"module 'granflow' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
