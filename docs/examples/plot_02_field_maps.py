"""
Maps of the fields
==================

The reference's maps of the drum (thesis §5): speed, stresses, pressure, packing
fraction, velocity gradient and inertial number, each on the (x, z) bins with the drum
outline. Windows of 10 snapshots are pooled exactly (the moments are summed, the fields
re-derived), then the maps show the mean over the windows.
"""

import matplotlib.pyplot as plt

import granflow as gf
import granflow.plot  # registers the ds.granflow accessor
from granflow.data import drum_run

path = drum_run()
steady = gf.features.steady_state(gf.features.settling(path))
ds = gf.open(path, frames=slice(int(steady.first_frame), None))
pooled = gf.fields.pool(ds, time=10).load()

# %%
# One map
# -------
# ``ds.granflow.map(name)`` takes a quantity name; ``granflow.plot.map`` any (x, z)
# DataArray. Both return the matplotlib Axes.
ax = pooled.granflow.map("speed")
ax.set_title("|v|")

# %%
# The figure set
# --------------
names = [
    "stress_kinetic_norm",
    "stress_contact_norm",
    "shear_stress_norm",
    "pressure",
    "packing_fraction",
    "velocity_gradient_norm",
    "velocity_gradient_relative_error",
    "inertial_number",
    "friction",
]
fig, axes = plt.subplots(3, 3, figsize=(12, 11), layout="constrained")
for ax, name in zip(axes.flat, names):
    pooled.granflow.map(name, ax=ax)
    ax.set_title(gf.plot.QUANTITIES[name].symbol)
plt.show()

# %%
# Standard errors
# ---------------
# ``pool(..., average=True)`` also gives each field's standard error of the mean over the
# windows, ``<name>_sem``.
mean = gf.fields.pool(ds, time=10, average=True)
ax = gf.plot.map(mean.pressure_sem.assign_attrs(drum_radius=ds.attrs["drum_radius"]))
ax.set_title("standard error of the pressure")
plt.show()
