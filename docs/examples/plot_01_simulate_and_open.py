"""
Simulate a drum and open the run
================================

A :class:`granflow.Scene` holds the beads, materials and drum; :func:`granflow.simulate`
runs it with the numba DEM engine and writes an H5MD trajectory; :func:`granflow.open`
turns the trajectory into continuum fields on the (x, z) bin grid, lazily.
"""

# %%
# The scene
# ---------
# :meth:`granflow.Scene.drum` builds the reference's drum with its materials (glass beads
# of 2500 kg m-3, a steel drum, Table 3.1 of the thesis), beads on a grid with random
# velocities. Here a small drum: 75 mm across, 12 mm (4 beads) long.
import tempfile

import matplotlib.pyplot as plt

import granflow as gf
from granflow.data import RUNS, drum_run

scene = gf.Scene.drum(**RUNS["drum"]["scene"])
print(scene)

# %%
# A short simulation
# ------------------
# ``snapshot_every`` steps between frames; the default time step is tc / 50. The file is
# valid at every instant: a killed run continues with ``resume=True``.
out = tempfile.mkdtemp()
result = gf.simulate(scene, f"{out}/run.h5", duration=0.01, snapshot_every=1000, progress=False)
print(result)

# %%
# The run the examples share
# --------------------------
# The same scene simulated for 1.2 s (frames every 10 ms) — simulated once and cached.
path = drum_run()
ds = gf.open(path)
ds

# %%
# Settling
# --------
# The head, departure shoulder and centre of mass of the bed (thesis §3.4.3), and the
# first steady frame that :func:`granflow.features.steady_state` proposes.
series = gf.features.settling(path)
steady = gf.features.steady_state(series)
gf.plot.plot_settling(series, steady)
print(f"steady from frame {int(steady.first_frame)} (t = {float(steady.first_time):.2f} s)")
plt.show()
