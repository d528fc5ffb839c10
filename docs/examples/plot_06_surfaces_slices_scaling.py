"""
Surfaces, slices and the thickness–flux scaling
================================================

The flowing layer lies between the equilibrium surface (where the velocity turns,
thesis Algorithm 2) and the free surface (the top of the bed). Slices across its middle
give the thickness h and the flux; the scaled flux follows ``√Q* = a (h/d)^m``
(thesis §7).
"""

import matplotlib.pyplot as plt

import granflow as gf
from granflow.data import drum_run

path = drum_run()
steady = gf.features.steady_state(gf.features.settling(path))
# This small drum's flowing layer is only ~4 beads thick: bins of 1.5 d (instead of the
# reference's 2.5 d) resolve it with the two bins per slice the slices need.
ds = gf.open(path, bin_size=1.5, frames=slice(int(steady.first_frame), None))
pooled = gf.fields.pool(ds, time=10).load()

free = gf.features.free_surface(pooled)
eq = gf.features.equilibrium_surface(pooled, free=free)
centre = gf.features.centre_of_circulation(pooled, equilibrium=eq)
sl = gf.features.slices(pooled, s=10, n=20, normal_to="free", free=free, equilibrium=eq)

fig, (a, b) = plt.subplots(1, 2, figsize=(12, 5), layout="constrained")
gf.plot.plot_features(pooled, free, eq, centre, ax=a)
gf.plot.plot_features(pooled, free, eq, sl, ax=b, legend=False)
plt.show()

# %%
# The scaling law
# ---------------
fit = gf.features.fit_scaling(sl)
m = fit["value"].sel(param="m")
print(
    f"m = {float(m):.2f}, 95 % interval [{float(fit.ci_low.sel(param='m')):.2f}, "
    f"{float(fit.ci_high.sel(param='m')):.2f}]; <v_t> ~ h^{2 * float(m) - 1:.2f}"
)
ax = gf.plot.plot_scaling(sl, fit)
ax.set_xscale("log")
ax.set_yscale("log")
plt.show()

# %%
# The rising flux through the centre of circulation
# --------------------------------------------------
gf.features.rising_flux(pooled, free=free, equilibrium=eq, centre=centre)
