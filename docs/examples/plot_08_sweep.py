"""
A sweep across speeds
=====================

The reference ran the drum at nine speeds, each starting from the settled state of the
next slower one. :func:`granflow.sweep.sweep` builds that chain as dask tasks on a
LocalCluster (or an existing cluster), resumably; :func:`granflow.open_sweep` opens the
runs as one Dataset with an ``rpm`` dimension. Here three speeds of a very small drum,
for a few hundredths of a second each — the command line for the real test space is
``granflow sweep --rpm 7:63:7 -o sweep/``.
"""

import hashlib
import json
import os
import pathlib

import matplotlib.pyplot as plt

import granflow as gf
import granflow.plot
from granflow.sweep import sweep

cache = pathlib.Path(os.environ.get("GRANFLOW_EXAMPLE_CACHE", "."))
params = dict(scene={"drum_diameter": 0.048, "drum_length": 0.009, "fill": 0.35},
              settle=0.05, duration=0.05, snapshot_every=1000)
# the folder is named after the parameters: a sweep folder resumes only the same sweep
folder = cache / ("sweep-" + hashlib.sha1(json.dumps(params, sort_keys=True).encode())
                  .hexdigest()[:8])
result = sweep([20, 40, 60], folder, workers=2, threads=1, progress=False, **params)
print(f"{len(result.rpm)} speeds in {result.seconds:.1f} s, "
      f"{len(result.reused)} run files reused from a previous build")

runs = gf.open_sweep(result.out_dir)
runs

# %%
# One colour scale for every speed
# --------------------------------
fig = runs.granflow.panels("speed")
plt.show()
