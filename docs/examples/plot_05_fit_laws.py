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
# So the fits below keep the bins with 10⁻³ ≤ I ≤ 0.5 (about 20 bins of 2.5 d, each
# averaged over its windows). The first fit is da Cruz's linear law, whose two
# parameters any such range constrains; the sigmoid's three need more (below).
I_RANGE = (1e-3, 0.5)
fit = gf.laws.fit_friction(pooled, law="linear", I_range=I_RANGE)
fit

# %%
# Every law, side by side
# -----------------------
print(gf.laws.format_comparison(gf.laws.comparison_table(pooled, "friction", I_range=I_RANGE)))
print(gf.laws.format_comparison(gf.laws.comparison_table(pooled, "packing", I_range=I_RANGE)))

# %%
# How much the sigmoid is constrained
# -----------------------------------
# Jop's law has a plateau μ2 reached around I0; in this small drum the dense bins stop
# near I = 0.5, where μ is still rising, so its μ2 and I0 rest on a few bins. Whether the
# fit converges then depends on the range and on the run itself: the same run with its
# sums in another order (round-off, which a chaotic flow amplifies) has converged at
# I ≤ 0.5 and failed at I ≤ 1, or the other way round. Where it fails, ``comparison_table``
# records the failure and its reason (``fit_friction`` raises it as a ``FitError``, here
# that I0 ran to its bound). Fitting every bin instead (no ``I_range``) converges, but
# its μ2 and I0 are those of the saltating beads. A μ2 or I0 from a drum this small is
# therefore no measurement of the plateau; μ1 (the quasi-static friction) is the robust
# number, and the linear law's μ_min tracks it.
for i_range in ((1e-3, 0.3), (1e-3, 1.0), None):
    kw = {} if i_range is None else {"I_range": i_range}
    print("I_range:", i_range)
    print(gf.laws.format_comparison(gf.laws.comparison_table(pooled, "friction", **kw)))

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
