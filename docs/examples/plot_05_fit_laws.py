"""
Fitting μ(I) and φ(I)
=====================

The friction laws of da Cruz (linear), Jop (sigmoid) and the thesis (log-linear), and the
packing-fraction laws, fitted by least squares with parameter errors, 95 % intervals and
RMSE (thesis §6.5–6.6). As in the thesis, each bin is one point: its value averaged over
the windows of the pooled Dataset, so that a bin seen in seven windows does not count as
seven independent measurements (``samples="bin"``; see :doc:`/science`). Friction is
``|τ|_J / p`` — Jop's norm; the thesis's own tables use ``|τ| / p``, √2 larger.
"""

import matplotlib.pyplot as plt

import granflow as gf
from granflow.data import drum_run

path = drum_run()
steady = gf.features.steady_state(gf.features.settling(path))
ds = gf.open(path, frames=slice(int(steady.first_frame), None))
pooled = gf.fields.pool(ds, time=10).load()

# %%
# Which bins: the dense regime
# ----------------------------
# μ(I) is a law of dense flow. Above the free surface of this small drum (75 mm, 25
# beads across) a few beads saltate: those bins (packing fraction φ ≈ 0.03–0.3) reach
# I ≈ 30, far into the collisional regime (I > 0.2 in the thesis), and with them in the
# fit they alone set the sigmoid's plateau μ2 and its I0. The bins between I ≈ 0.5 and
# 1 are the loose edge of the free surface (φ ≈ 0.3–0.4, against 0.5–0.6 in the bed).
# So the fits below keep the bins with 10⁻³ ≤ I ≤ 0.5: 23 bins of 2.5 d, each averaged
# over its windows.
I_RANGE = (1e-3, 0.5)
fit = gf.laws.fit_friction(pooled, law="jop", I_range=I_RANGE)
fit

# %%
# Every law, side by side
# -----------------------
print(gf.laws.format_comparison(gf.laws.comparison_table(pooled, "friction", I_range=I_RANGE)))
print(gf.laws.format_comparison(gf.laws.comparison_table(pooled, "packing", I_range=I_RANGE)))

# %%
# The range matters, and the table says so. Up to I = 1 six edge bins join in; μ still
# rises through them without levelling off, so the data say nothing about a plateau and
# the sigmoid's I0 runs to its bound: ``comparison_table`` records the failure and its
# reason (``fit_friction`` raises it as a ``FitError``), and the laws that do fit have
# about five times the RMSE of the dense range. Fitting every bin instead (no
# ``I_range``) converges, but its μ2 and I0 are those of the saltating beads.
print(gf.laws.format_comparison(gf.laws.comparison_table(pooled, "friction", I_range=(1e-3, 1.0))))

# %%
# Against the literature
# ----------------------
print(gf.laws.format_literature_comparison(gf.laws.compare_with_literature(fit)))

# %%
# The scatter and the fits
# ------------------------
# The points are the fitted samples, one per bin: ``fit["n"]`` of them.
fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.5), layout="constrained")
gf.plot.plot_friction(pooled, ax=a, I_range=I_RANGE)
gf.plot.plot_packing(pooled, ax=b, I_range=I_RANGE)
plt.show()
