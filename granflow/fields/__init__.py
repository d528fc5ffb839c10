"""Continuum fields from particles: bin moments, derived fields, tensors, pooling."""

# --- binning, moments, derived fields, pooling (fields engineer) ---

# --- tensors, eigen-decompositions, coaxiality (laws engineer) ---
