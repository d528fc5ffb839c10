"""Constitutive laws and flow features of the rotating drum."""

# --- mu(I) and phi(I) laws, fits, literature constants, constitutive prediction ---

# --- flow features: settling, surfaces, slices, fluxes, ellipse, repose, scaling ---
