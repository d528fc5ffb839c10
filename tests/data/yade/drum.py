# A YADE rotating drum for granflow's YADE importer (tests/readers/test_yade.py).
#   yade -j1 -n -x tests/data/yade/drum.py OUTDIR   (Debian package yade, 2023.02a)
# 300 beads of 3 mm (+-10 %) in a facet drum (R = 30 mm, length 15 mm, closed ends) about
# y through the origin, turning at 35 rpm; the bed settles for 0.25 s, then three frames
# are exported 200 steps apart with granflow's exporter (granflow/readers/yade_export.py).
import math
import os
import sys

from yade import O, geom, pack, utils
from yade.wrapper import (
    Bo1_Facet_Aabb,
    Bo1_Sphere_Aabb,
    ForceResetter,
    FrictMat,
    Ig2_Facet_Sphere_ScGeom,
    Ig2_Sphere_Sphere_ScGeom,
    InsertionSortCollider,
    InteractionLoop,
    Ip2_FrictMat_FrictMat_FrictPhys,
    Law2_ScGeom_FrictPhys_CundallStrack,
    NewtonIntegrator,
    PyRunner,
    RotationEngine,
)

here = os.path.dirname(os.path.abspath(sys.argv[0]))  # __file__ is /usr/bin/yade here
sys.path.insert(0, os.path.join(here, "..", "..", "..", "granflow", "readers"))
from yade_export import GranflowExporter  # after the path: the exporter is a plain file

out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(here, "frames")
R, L, d, rpm = 0.03, 0.015, 0.003, 35.0
mat = O.materials.append(
    FrictMat(young=2e7, poisson=0.3, frictionAngle=math.atan(0.5), density=2500.0)
)
drum = O.bodies.append(
    geom.facetCylinder(
        center=(0, L / 2, 0),
        radius=R,
        height=L,
        orientation=utils.Quaternion((1, 0, 0), math.pi / 2),
        segmentsNumber=40,
        wallMask=7,
        material=mat,
    )
)
sp = pack.SpherePack()
sp.makeCloud(
    (-0.65 * R, d / 2, -0.65 * R),
    (0.65 * R, L - d / 2, 0.65 * R),
    rMean=d / 2,
    rRelFuzz=0.1,
    num=300,
    seed=1,
)
beads = O.bodies.append([utils.sphere(c, r, material=mat) for c, r in sp])
exporter = GranflowExporter(out, drum=drum)
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Facet_Aabb()]),
    InteractionLoop(
        [Ig2_Sphere_Sphere_ScGeom(), Ig2_Facet_Sphere_ScGeom()],
        [Ip2_FrictMat_FrictMat_FrictPhys()],
        [Law2_ScGeom_FrictPhys_CundallStrack()],
    ),
    # between InteractionLoop and NewtonIntegrator: one state for positions and forces
    (runner := PyRunner(command="exporter.frame()", iterPeriod=200, dead=True)),
    RotationEngine(
        ids=drum,
        rotationAxis=(0, 1, 0),
        rotateAroundZero=True,
        zeroPoint=(0, 0, 0),
        angularVelocity=rpm * 2 * math.pi / 60,
    ),
    NewtonIntegrator(gravity=(0, 0, -9.81), damping=0.2),
]
O.dt = 0.5 * utils.PWaveTimeStep()
settle = int(0.25 / O.dt) // 200 * 200
O.run(settle, True)
runner.dead = False
O.run(2 * 200 + 1, True)
print(f"granflow-yade: {len(beads)} beads, dt {O.dt:.3g} s, {exporter.frames} frames -> {out}")
