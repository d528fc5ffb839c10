"""Continuum fields from particles: bin moments, derived fields, tensors, pooling."""

# --- binning, moments, derived fields, pooling (fields engineer) ---
from ._derive import FIELD_ATTRS, derive, regression  # noqa: E402
from ._grid import Grid  # noqa: E402
from ._moments import MOMENT_ATTRS, MOMENT_DIMS, frame_moments, frame_moments_start, moments_to_dataset  # noqa: E402
from ._pool import average, pool  # noqa: E402

# the laws engineer appends the tensor names to __all__ in their section
__all__ = [
    "Grid",
    "frame_moments",
    "frame_moments_start",
    "moments_to_dataset",
    "derive",
    "pool",
    "average",
    "regression",
    "MOMENT_DIMS",
    "MOMENT_ATTRS",
    "FIELD_ATTRS",
]
# --- end binning, moments, derived fields, pooling (fields engineer) ---

# --- tensors, eigen-decompositions, coaxiality (laws engineer) ---
from ._tensors import (  # noqa: E402
    alignment,
    coaxiality,
    colinearity,
    compressibility,
    major_axis_angle,
    principal,
    tensor_measures,
    uniqueness,
)

_TENSOR_NAMES = [
    "alignment",
    "coaxiality",
    "colinearity",
    "compressibility",
    "major_axis_angle",
    "principal",
    "tensor_measures",
    "uniqueness",
]
__all__ += _TENSOR_NAMES
# --- end tensors (laws engineer) ---
