"""
Choosing speed versus accuracy
==============================

Every trade of granflow is an explicit parameter with a documented default: the time
step of the engine, the bin size and the pooling window of the fields, the regression
method of the velocity gradient. This example measures three of them; the benchmarks
(:doc:`/benchmarks/index`) measure all of them on the full-size drum.
"""

import time

import matplotlib.pyplot as plt
import numpy as np

import granflow as gf
from granflow.data import drum_run

# %%
# The time step: restitution of a head-on collision
# --------------------------------------------------
# The linear spring-dashpot gives restitution exactly e_n and contact duration t_c; the
# integrator's error shows as the departure from them, against t_c / dt.
glass = gf.Material(
    density=2500,
    friction=0.0,
    restitution_normal=0.56,
    restitution_tangential=0.46,
    contact_duration=1e-4,
)
r = 0.0015
ratios = [10, 20, 50, 100]
errors = []
for n in ratios:
    dt = 1e-4 / n  # t_c / dt = 10 is warned about (TimeStepWarning): it is the point here
    scene = gf.Scene(
        np.array([[-0.002, 0.0, 0.0], [0.002, 0.0, 0.0]]),
        r,
        velocities=np.array([[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]]),
        material=glass,
        gravity=(0.0, 0.0, 0.0),
    )
    engine = gf.dem.Engine(scene, dt)
    engine.step(int(round(0.008 / dt)))
    v = engine.v  # after the collision: separation speed / approach speed (1 m/s)
    e = (v[1, 0] - v[0, 0]) / 1.0
    errors.append(abs(e - 0.56) / 0.56)
fig, ax = plt.subplots(figsize=(5, 3.5), layout="constrained")
ax.loglog(ratios, errors, "o-")
ax.set_xlabel("t_c / dt")
ax.set_ylabel("relative error of e_n")
plt.show()

# %%
# Bin size and window: noise against cost
# ---------------------------------------
path = drum_run()
rows = []
for bin_size in (1.5, 2.5, 4.0):
    for window in (5, 20):
        t0 = time.perf_counter()
        mean = gf.fields.pool(
            gf.open(path, bin_size=bin_size, frames=slice(60, None)), time=window, average=True
        )
        seconds = time.perf_counter() - t0
        rel = (mean.pressure_sem / mean.pressure).where(mean.inside)
        rows.append((bin_size, window, int(mean.inside.sum()), float(rel.median()), seconds))
print("bin (d)  window  bins inside  median sem/p  seconds")
for row in rows:
    print("{:7.1f}  {:6d}  {:11d}  {:12.3f}  {:7.2f}".format(*row))

# %%
# The regression method of the velocity gradient
# ----------------------------------------------
# ``method="full"`` (multivariate least squares, the default) against the thesis's nine
# one-dimensional regressions (``"componentwise"``), biased when positions are correlated.
full = gf.fields.pool(gf.open(path, frames=slice(60, None)), time=10).load()
comp = gf.fields.pool(gf.open(path, frames=slice(60, None), method="componentwise"), time=10).load()
d = np.abs(full.velocity_gradient - comp.velocity_gradient).where(full.inside)
scale = np.abs(full.velocity_gradient).where(full.inside)
print(
    f"median |L_full - L_componentwise| / |L_full| = "
    f"{float((d.sum(['i', 'j']) / scale.sum(['i', 'j'])).median()):.3f}"
)
