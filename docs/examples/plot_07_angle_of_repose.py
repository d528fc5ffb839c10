"""
The dynamic angle of repose
===========================

The global dynamic angle of repose is the angle of the semi-major axis of the ellipse
fitted to the equilibrium surface (Fitzgibbon's direct least squares in the stable form
of Halir & Flusser); local angles are those of the tangents to the surfaces at the slices.
"""

import matplotlib.pyplot as plt

import granflow as gf
from granflow.data import drum_run

path = drum_run()
steady = gf.laws.steady_state(gf.laws.settling(path))
# This small drum's flowing layer is only ~4 beads thick: bins of 1.5 d (instead of the
# reference's 2.5 d) resolve it with the two bins per slice the slices need.
ds = gf.open(path, bin_size=1.5, frames=slice(int(steady.first_frame), None))
pooled = gf.fields.pool(ds, time=10).load()

eq = gf.laws.equilibrium_surface(pooled)
repose = gf.laws.dynamic_repose(eq)
print(f"dynamic angle of repose: {abs(float(repose.angle)):.1f}°")
gf.laws.plot_features(pooled, eq, repose)
plt.show()

# %%
# Local angles along the layer
# ----------------------------
sl = gf.laws.slices(pooled)
fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
ax.plot(sl.arc_fraction, sl.repose_free, "o-", label="free surface")
ax.plot(sl.arc_fraction, sl.repose_equilibrium, "s-", label="equilibrium surface")
ax.set_xlabel("position along the layer (fraction of its length)")
ax.set_ylabel("local repose angle (degree)")
ax.legend()
plt.show()
