"""Continuum fields from particles: bin moments, derived fields, tensors, pooling."""

# --- binning, moments, derived fields, pooling (fields engineer) ---

# --- tensors, eigen-decompositions, coaxiality (laws engineer) ---
from ._tensors import (  # noqa: E402
    coaxiality,
    colinearity,
    compressibility,
    major_axis_angle,
    principal,
    tensor_measures,
    uniqueness,
)

_TENSOR_NAMES = [
    "coaxiality",
    "colinearity",
    "compressibility",
    "major_axis_angle",
    "principal",
    "tensor_measures",
    "uniqueness",
]
# --- end tensors (laws engineer) ---
