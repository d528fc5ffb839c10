"""granflow.h5md: the trajectory file format, in one place (the bottom layer).

The layout (paths, record schemas, units, versions) is defined once in
:mod:`granflow.h5md.layout` and described in ``docs/h5md.rst``. On it stand

* the writer, :class:`TrajectoryWriter` (:mod:`~granflow.h5md.writer`), crash-safe, with
  :func:`run_annotations` for extra ``/parameters``;
* the restart checkpoint, :func:`read_checkpoint` and :func:`has_checkpoint`
  (:mod:`~granflow.h5md.checkpoint`; the writer writes it);
* the one raw reader, :class:`H5MDSource` (:mod:`~granflow.h5md.source`): frames in SI,
  the ragged contact lists (:class:`Contacts`), plus :func:`read_observables`,
  :func:`read_parameters`, :func:`read_scene` and :func:`n_frames` for what needs no
  particles;
* :func:`is_live`: whether a run is writing the file now (HDF5's write lock);
* the unit parser of H5MD ``unit`` attributes, :func:`si_factor`
  (:mod:`~granflow.h5md.units`).

Everything above this package (the DEM engine, the readers, the analyses) reads and
writes trajectories through these names; this package imports nothing from granflow but
:mod:`granflow.errors`.

Examples
--------
>>> from granflow import h5md
>>> h5md.layout.STEP
'/particles/beads/position/step'
"""

from . import layout
from ._files import is_live
from .checkpoint import has_checkpoint, read_checkpoint
from .source import (
    SI_UNITS,
    Contacts,
    H5MDSource,
    Observables,
    is_h5md,
    n_frames,
    read_observables,
    read_parameters,
    read_scene,
)
from .units import si_factor
from .writer import COMPRESSION_CHOICES, DEFAULT_COMPRESSION, TrajectoryWriter, run_annotations

__all__ = [
    "layout",
    "TrajectoryWriter",
    "run_annotations",
    "COMPRESSION_CHOICES",
    "DEFAULT_COMPRESSION",
    "read_checkpoint",
    "has_checkpoint",
    "H5MDSource",
    "Contacts",
    "Observables",
    "SI_UNITS",
    "read_observables",
    "read_parameters",
    "read_scene",
    "n_frames",
    "is_h5md",
    "si_factor",
    "is_live",
]
