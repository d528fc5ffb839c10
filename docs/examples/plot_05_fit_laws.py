"""
Fitting μ(I) and φ(I)
=====================

The friction laws of da Cruz (linear), Jop (sigmoid) and the thesis (log-linear), and the
packing-fraction laws, fitted by least squares to one point per bin (its mean over the
pooled windows), with parameter errors, 95 % intervals and RMSE (thesis §6.5–6.6). Friction is ``|τ|_J / p`` — Jop's norm;
the thesis's own tables use ``|τ| / p``, √2 larger (see :doc:`/science`).
"""

import matplotlib.pyplot as plt

import granflow as gf
from granflow.data import drum_run

path = drum_run()
steady = gf.features.steady_state(gf.features.settling(path))
ds = gf.open(path, frames=slice(int(steady.first_frame), None))
pooled = gf.fields.pool(ds, time=10).load()

# %%
# One law
# -------
fit = gf.laws.fit_friction(pooled, law="jop")
fit

# %%
# Every law, side by side
# -----------------------
print(gf.laws.format_comparison(gf.laws.comparison_table(pooled, "friction")))
print(gf.laws.format_comparison(gf.laws.comparison_table(pooled, "packing")))

# %%
# Against the literature
# ----------------------
print(gf.laws.format_literature_comparison(gf.laws.compare_with_literature(fit)))

# %%
# The scatter and the fits
# ------------------------
# The points are the fitted samples, one per bin: ``fit["n"]`` of them.
fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.5), layout="constrained")
gf.plot.plot_friction(pooled, ax=a)
gf.plot.plot_packing(pooled, ax=b)
plt.show()
