"""Export a YADE simulation for granflow: run INSIDE YADE, needs numpy only.

YADE has no standard trajectory format, and its Python (Debian's ``python3``, with YADE's
own numpy) cannot import granflow (no h5py there, and another environment's compiled
packages do not mix with it). So this file imports nothing from granflow: copy it beside
the YADE script (``python -m granflow.readers.yade --exporter`` prints where it is), and
add one engine::

    from yade_export import GranflowExporter
    exporter = GranflowExporter("frames/")          # one .npz per frame
    O.engines = [
        ForceResetter(),
        InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Facet_Aabb()]),
        InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Facet_Sphere_ScGeom()],
                        [Ip2_FrictMat_FrictMat_FrictPhys()],
                        [Law2_ScGeom_FrictPhys_CundallStrack()]),
        PyRunner(command="exporter.frame()", iterPeriod=200),   # here: see below
        NewtonIntegrator(gravity=(0, 0, -9.81), damping=0.0),
    ]

then, with granflow (``granflow convert yade frames/ -o run.h5``, or
:func:`granflow.readers.yade.convert`) the frames become a granflow H5MD file with its
contacts. The PyRunner sits between ``InteractionLoop`` and ``NewtonIntegrator``: there
the positions, the contact points, the interaction forces and the per-body force sums
``O.forces.f(id)`` all belong to one state (after ``NewtonIntegrator`` the positions
have moved on by one step), so the per-bead force balance closes to round-off on every
exported frame. Velocities there are YADE's leapfrog mid-step velocities, at t - dt/2.

Each frame file holds, in YADE's units (SI): ``step`` (``O.iter``), ``time``, ``dt``,
the spheres' ``ids``, ``radius``, ``mass``, ``position``, ``velocity``,
``angular_velocity``, ``force`` (``O.forces.f``), and every real interaction touching a
sphere: ``id1``, ``id2``, ``normal_force`` and ``shear_force`` (``i.phys``; YADE's
``Law2_ScGeom_*`` apply ``-(normalForce + shearForce)`` to ``id1``) and the
``contact_point`` (``i.geom``). ``meta.json`` (written with the first frame) names the
gravity of ``NewtonIntegrator``, the periodic cell, the walls (non-sphere bodies) and the
YADE version.
"""

from __future__ import annotations

import json
import os

import numpy as np

FORMAT = "granflow-yade-frames 1"


class GranflowExporter:
    """Write the state of YADE's ``O`` as one ``frame_<step>.npz`` per call.

    Parameters
    ----------
    folder : str
        Output folder (created).
    drum : sequence of int, optional
        Body ids of the drum (granflow's wall -1); default: every non-sphere body.
    """

    def __init__(self, folder: str, drum=None):
        self.folder = folder
        self.drum = None if drum is None else [int(i) for i in drum]
        self.frames = 0
        os.makedirs(folder, exist_ok=True)

    def frame(self) -> str:
        """Export the current state; returns the file written."""
        import yade  # only inside YADE

        O = yade.Omega()
        spheres = [b for b in O.bodies if b is not None and isinstance(b.shape, yade.Sphere)]
        ids = np.array([b.id for b in spheres], np.int64)
        sphere = set(ids.tolist())

        def vec(v):
            return (v[0], v[1], v[2])

        data = {
            "step": np.int64(O.iter),
            "time": np.float64(O.time),
            "dt": np.float64(O.dt),
            "ids": ids,
            "radius": np.array([b.shape.radius for b in spheres], np.float64),
            "mass": np.array([b.state.mass for b in spheres], np.float64),
            "position": np.array([vec(b.state.pos) for b in spheres], np.float64).reshape(-1, 3),
            "velocity": np.array([vec(b.state.vel) for b in spheres], np.float64).reshape(-1, 3),
            "angular_velocity": np.array(
                [vec(b.state.angVel) for b in spheres], np.float64
            ).reshape(-1, 3),
            # sync: per-thread force buffers summed first (OpenMP builds; a no-op after)
            "force": np.array(
                [vec(O.forces.f(b.id, sync=True)) for b in spheres], np.float64
            ).reshape(-1, 3),
        }
        rows = []
        for i in O.interactions:
            if not i.isReal or (i.id1 not in sphere and i.id2 not in sphere):
                continue
            rows.append(
                (
                    i.id1,
                    i.id2,
                    *vec(i.phys.normalForce),
                    *vec(i.phys.shearForce),
                    *vec(i.geom.contactPoint),
                )
            )
        table = np.array(rows, np.float64).reshape(-1, 11)
        data.update(
            id1=table[:, 0].astype(np.int64),
            id2=table[:, 1].astype(np.int64),
            normal_force=table[:, 2:5],
            shear_force=table[:, 5:8],
            contact_point=table[:, 8:11],
        )
        if self.frames == 0:
            self._meta(O, yade, sphere)
        path = os.path.join(self.folder, f"frame_{O.iter:010d}.npz")
        np.savez_compressed(path, **data)
        self.frames += 1
        return path

    def _meta(self, O, yade, sphere):
        gravity = [0.0, 0.0, 0.0]
        for e in O.engines:
            if type(e).__name__ == "NewtonIntegrator":
                gravity = [float(g) for g in e.gravity]
        walls = [b.id for b in O.bodies if b is not None and b.id not in sphere]
        cell = None
        if O.periodic:
            h = O.cell.hSize
            cell = [[float(h[r, c]) for c in range(3)] for r in range(3)]
        meta = {
            "format": FORMAT,
            "yade_version": getattr(yade.config, "version", "unknown")
            if hasattr(yade, "config")
            else "unknown",
            "units": "si",
            "gravity": gravity,
            "periodic_cell": cell,
            "walls": walls,
            "drum": self.drum if self.drum is not None else walls,
            "force_on_id1": "-(normalForce + shearForce)",
        }
        with open(os.path.join(self.folder, "meta.json"), "w") as f:
            json.dump(meta, f, indent=1)
