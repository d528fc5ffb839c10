"""
Is the flow incompressible?
===========================

Jop's μ(I) law assumes an isochoric flow, tr D ≈ 0 (thesis §6.2). The divergence
``div v = tr D`` and the ratio of the volumetric to the deviatoric strain rate
``|D_vol| / |D_dev|`` test it bin by bin.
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

fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5), layout="constrained")
pooled.granflow.map("divergence", ax=a)
pooled.granflow.map("compressibility", ax=b)
plt.show()

# %%
# How many bins are nearly isochoric?
# -----------------------------------
ratio = gf.plot.quantity(pooled, "compressibility").where(pooled.inside)
r = ratio.values[np.isfinite(ratio.values)]
fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
ax.hist(r, bins=np.geomspace(max(r.min(), 1e-4), r.max(), 40))
ax.set_xscale("log")
ax.set_xlabel("|D_vol| / |D_dev|")
ax.set_ylabel("bins x windows")
plt.show()
print(
    f"{np.mean(r < 0.1):.0%} of the bins have |D_vol| < 0.1 |D_dev|; "
    f"median ratio {np.median(r):.3f}"
)
