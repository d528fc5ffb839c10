"""
A sweep across speeds
=====================

The reference ran the drum at nine speeds, each starting from the settled state of the
next slower one. :func:`granflow.sweep.sweep` builds that chain as dask tasks on a
LocalCluster (or an existing cluster), resumably; :func:`granflow.open_sweep` opens the
runs as one Dataset with an ``rpm`` dimension. Here three speeds of a very small drum
(:func:`granflow.data.sweep_runs`: each speed settles 0.5 s, then records 0.5 s of steady
flow) — the command line for the real test space is
``granflow sweep --rpm 7:63:7 -o sweep/``.
"""

import matplotlib.pyplot as plt

import granflow as gf
import granflow.plot
from granflow.data import SWEEP, sweep_runs

print(SWEEP)  # the arguments of granflow.sweep.sweep
result = sweep_runs()
print(
    f"{len(result.rpm)} speeds in {result.seconds:.1f} s, "
    f"{len(result.reused)} run files reused from a previous build"
)

runs = gf.open_sweep(result.out_dir)
runs

# %%
# One colour scale for every speed
# --------------------------------
fig = runs.granflow.panels("speed")
plt.show()
