"""Continuum fields from particles: bin moments, derived fields, tensors, pooling."""

from ._derive import FIELD_ATTRS, derive, derive_arrays, regression
from ._grid import Grid
from ._moments import (
    MOMENT_ATTRS,
    MOMENT_DIMS,
    frame_moments,
    frame_moments_start,
    moments_to_dataset,
    stack_moments,
)
from ._pool import average, pool
from ._tensors import (
    alignment,
    coaxiality,
    colinearity,
    compressibility,
    major_axis_angle,
    principal,
    tensor_measures,
    uniqueness,
)

__all__ = [
    "Grid",
    "frame_moments",
    "frame_moments_start",
    "moments_to_dataset",
    "stack_moments",
    "derive",
    "derive_arrays",
    "pool",
    "average",
    "regression",
    "MOMENT_DIMS",
    "MOMENT_ATTRS",
    "FIELD_ATTRS",
    "alignment",
    "coaxiality",
    "colinearity",
    "compressibility",
    "major_axis_angle",
    "principal",
    "tensor_measures",
    "uniqueness",
]
