"""
Coaxiality and anisotropy
=========================

The second assumption of the μ(I) law is that τ and D are colinear (thesis §6.3–6.4):
their principal directions coincide (coaxiality θ = 0) and their principal values scale
alike. θ is NaN where either tensor has repeated eigenvalues: an undefined angle is never
reported as a number.
"""

import matplotlib.pyplot as plt
import numpy as np

import granflow as gf
import granflow.plot
from granflow.data import drum_run

path = drum_run()
steady = gf.features.steady_state(gf.features.settling(path))
ds = gf.open(path, frames=slice(int(steady.first_frame), None))
pooled = gf.fields.pool(ds, time=10).load()

# %%
# θ on the bins, and its distribution
# -----------------------------------
fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5), layout="constrained")
pooled.granflow.map("coaxiality", ax=a)
H = gf.plot.coaxiality_histograms({"35 rpm": pooled})
b.stairs(H.values[0], H.attrs["theta_edges"], fill=True)
b.set_xscale("log")
b.set_xlabel("θ (degree)")
b.set_ylabel("fraction of bins")
plt.show()
theta = pooled.coaxiality.where(pooled.inside).values
print(
    f"median θ = {np.nanmedian(theta):.1f}°, {np.mean(theta[np.isfinite(theta)] < 10):.0%} "
    "of the bins below 10°"
)

# %%
# The tensor measures
# -------------------
# Principal values and directions of τ and D in the (x, z) plane, the uniqueness of each
# and the colinearity ratios ζ1/δ1 and ζ2/δ2.
measures = gf.fields.tensor_measures(pooled)
print(list(measures.data_vars))
gf.plot.plot_colinearity(pooled)
plt.show()
