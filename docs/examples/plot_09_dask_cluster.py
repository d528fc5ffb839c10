"""
Analysing on a dask cluster
===========================

:func:`granflow.open` with ``chunks`` returns dask-backed variables; the per-snapshot bin
moments are extensive sums, so pooling on any number of workers gives exactly the serial
answer. Here a LocalCluster of two processes; ``Client("tcp://host:8786")`` would use an
existing cluster the same way.
"""

import logging

import matplotlib.pyplot as plt
import numpy as np
from distributed import Client, LocalCluster

import granflow as gf
import granflow.plot
from granflow.data import drum_run

path = drum_run()

with (
    LocalCluster(
        n_workers=2, threads_per_worker=1, dashboard_address=None, silence_logs=logging.CRITICAL
    ) as cluster,
    Client(cluster) as client,
):
    lazy = gf.open(path, chunks={"time": 10})
    print(type(lazy.pressure.data))
    on_cluster = gf.fields.pool(lazy, time=10).compute()

serial = gf.fields.pool(gf.open(path), time=10).load()
diff = np.nanmax(np.abs(on_cluster.pressure.values - serial.pressure.values))
print(
    f"largest difference of the pooled pressure, cluster vs serial: {diff:.3g} Pa "
    f"(pressure up to {float(serial.pressure.max()):.3g} Pa)"
)

# %%
# The pooled pressure computed on the cluster, mean over the windows
# -------------------------------------------------------------------
on_cluster.granflow.map("pressure")
plt.show()
