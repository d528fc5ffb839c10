"""
A LAMMPS run
============

Most dense granular flows are simulated with LAMMPS. This example takes the small drum
run that LAMMPS itself made for granflow's tests (``tests/data/lammps``: 174 beads of 3 mm
in an 18 mm drum, periodic along its axis, turning at 35 rpm; three frames 200 steps
apart), converts its text dumps into granflow's layout, and maps its fields: contact
stress included, because the contacts come with it (see :doc:`/importers` for the LAMMPS
lines that write these dumps).
"""

import pathlib
import tempfile
import warnings

import matplotlib.pyplot as plt
import numpy as np

import granflow as gf
import granflow.plot  # registers the ds.granflow accessor
from granflow.h5md import read_observables
from granflow.readers import lammps

try:
    here = pathlib.Path(__file__).resolve().parent
except NameError:  # run in a notebook
    here = pathlib.Path.cwd()
data = here.parent.parent / "tests" / "data" / "lammps"

# %%
# Convert
# -------
# The atoms dump (``dump custom``: ids, radii, masses, positions, velocities, forces and
# the wall contacts of ``fix wall/gran/region ... contacts``) and the pair contacts
# (``dump local`` of ``compute pair/local``). ``preset="lammps"`` names the columns of the
# recipe; the numbers given are in the run's units (``units si`` here).
out = pathlib.Path(tempfile.mkdtemp()) / "lammps_drum.h5"
with warnings.catch_warnings():
    # later frames do not balance to round-off (below); the converter says so
    warnings.simplefilter("ignore", lammps.ForceBalanceWarning)
    lammps.convert(
        data / "atoms.si.dump",
        out,
        contacts=data / "contacts.si.dump.gz",
        dt=5e-6,
        preset="lammps",
        drum_radius=0.018,
        gravity=9.81,
    )
ds = gf.open(out, bin_size=2.0)
print(
    ds.sizes["time"],
    "frames at steps",
    ds.step.values,
    "; ",
    int(ds["bead_count"].isel(time=0).sum()),
    "beads",
)

# %%
# Maps
# ----
# The bins are 2 bead diameters; the drum has only 174 beads, so these maps are coarse
# (and one snapshot each), but they are LAMMPS's run seen through granflow's fields.
fig, axes = plt.subplots(1, 3, figsize=(12, 4), layout="constrained")
mean = ds.mean("time", keep_attrs=True)  # the attributes carry the drum outline
for ax, name in zip(axes, ["packing_fraction", "speed", "pressure"]):
    mean.granflow.map(name, ax=ax)
    ax.set_title(gf.plot.QUANTITIES[name].symbol)
plt.show()

# %%
# The force balance
# -----------------
# On import every frame is checked: per bead, the pair and wall records plus m g against
# LAMMPS's dumped force. It closes to round-off only on the first frame, written at the
# set-up step of the dumping ``run``: ``compute pair/local`` evaluates the pair forces
# again after the step, with the end-of-step velocities, so on later frames the damping
# terms differ by O(dt). The converter stores the residual per frame as observables.
obs = read_observables(out)
rel = obs.values["force_balance_relative"]
for step, r, n in zip(obs.step, rel, obs.values["force_balance_residual"]):
    print(f"step {step}: largest per-bead residual {n:.2g} N = {r:.2g} of the median contact force")
assert rel[0] < 1e-9 and np.all(rel[1:] > 1e-3)

# %%
# The same kinetic fields without converting
# ------------------------------------------
# ``gf.open`` also takes an MDAnalysis ``Universe``; MDAnalysis's LAMMPSDUMP reader does
# not convert units, so granflow asks for the run's style (``units="si"``) and time step.
import MDAnalysis as mda

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # MDAnalysis's notes on guessed attributes
    u = mda.Universe(
        str(data / "atoms.si.dump"),
        format="LAMMPSDUMP",
        topology_format="LAMMPSDUMP",
        dt=5e-6,
        additional_columns=["radius"],
    )
du = gf.open(u, units="si", drum_radius=0.018, bin_size=2.0)
diff = float(np.nanmax(np.abs(du.velocity - ds.velocity)) / np.nanmax(np.abs(ds.velocity)))
print(f"velocity of the Universe vs the converted file: {diff:.1g} (float32 positions)")
