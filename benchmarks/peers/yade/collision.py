# Two-sphere head-on collision (and sphere-on-fixed-facet) with the drum's ViscElMat parameters.
# Measures normal restitution e = v_out/v_in (relative normal speed) and contact duration vs dt.
# usage: yade -n -j1 -x collision.py   -> writes collision_results.json next to this script
import json
import math
import os
import sys

from yade import *
from yade import utils

try:
    from yade.minieigenHP import Vector3
except ImportError:
    from minieigen import Vector3

here = os.environ.get("GF_OUT") or os.path.dirname(os.path.abspath(sys.argv[0]))
tc, en_bb, et_bb, en_bw, et_bw, rho, r = 1e-4, 0.56, 0.46, 0.46, 0.46, 2500.0, 1.5e-3
mu_bb, mu_bw = 0.5, 0.95
gap = 2e-6  # initial surface gap [m]


def setup(kind, dt, v):
    O.reset()
    g = globals()["gap"]
    mb = O.materials.append(
        ViscElMat(tc=tc, en=en_bb, et=et_bb, frictionAngle=math.atan(mu_bb), density=rho)
    )
    md = O.materials.append(
        ViscElMat(tc=tc, en=en_bw, et=et_bw, frictionAngle=math.atan(mu_bw), density=rho)
    )
    if kind == "sphere-sphere":
        a = O.bodies.append(utils.sphere((0, 0, 0), r, material=mb))
        b = O.bodies.append(utils.sphere((2 * r + g, 0, 0), r, material=mb))
        O.bodies[a].state.vel = Vector3(v / 2, 0, 0)
        O.bodies[b].state.vel = Vector3(-v / 2, 0, 0)
    else:  # sphere falling (no gravity) onto a large fixed facet in the plane x = 0
        a = O.bodies.append(
            utils.facet(
                (Vector3(0, -0.01, -0.01), Vector3(0, 0.02, -0.01), Vector3(0, -0.01, 0.02)),
                material=md,
                fixed=True,
            )
        )
        b = O.bodies.append(utils.sphere((r + g, 0, 0), r, material=mb))
        O.bodies[b].state.vel = Vector3(-v, 0, 0)
    O.engines = [
        ForceResetter(),
        InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Facet_Aabb()]),
        InteractionLoop(
            [Ig2_Sphere_Sphere_ScGeom(), Ig2_Facet_Sphere_ScGeom()],
            [
                Ip2_ViscElMat_ViscElMat_ViscElPhys(
                    en=MatchMaker(matches=((mb, mb, en_bb), (mb, md, en_bw))),
                    et=MatchMaker(matches=((mb, mb, et_bb), (mb, md, et_bw))),
                    frictAngle=MatchMaker(
                        matches=((mb, mb, math.atan(mu_bb)), (mb, md, math.atan(mu_bw)))
                    ),
                )
            ],
            [Law2_ScGeom_ViscElPhys_Basic()],
        ),
        NewtonIntegrator(damping=0.0, gravity=(0, 0, 0)),
    ]
    O.dt = dt
    return a, b


def overlap(kind, a, b):
    if kind == "sphere-sphere":
        return 2 * r - (O.bodies[b].state.pos - O.bodies[a].state.pos).norm()
    return r - O.bodies[b].state.pos[0]


def relvel(kind, a, b):
    return O.bodies[b].state.vel[0] - O.bodies[a].state.vel[0]


def collide(kind, dt, v):
    a, b = setup(kind, dt, v)
    v_in = relvel(kind, a, b)
    t_on = t_off = None
    phys = None
    nstep_contact = 0
    fmin = 0.0
    prev = (O.time, overlap(kind, a, b))
    for _k in range(int(20 * tc / dt) + 200):
        O.step()
        d = overlap(kind, a, b)
        t = O.time
        fx = O.forces.f(b)[0]
        i = O.interactions[a, b] if O.interactions.has(a, b) else None
        real = bool(i is not None and i.isReal)
        if real:
            nstep_contact += 1
            fmin = min(fmin, fx)
            if phys is None:
                phys = dict(
                    kn=i.phys.kn,
                    cn=i.phys.cn,
                    ks=i.phys.ks,
                    cs=i.phys.cs,
                    tanphi=i.phys.tangensOfFrictionAngle,
                )
        # linear interpolation of geometric overlap zero crossings
        if t_on is None and prev[1] <= 0 < d:
            t_on = prev[0] + (t - prev[0]) * (0 - prev[1]) / (d - prev[1])
        if t_on is not None and t_off is None and prev[1] > 0 >= d:
            t_off = prev[0] + (t - prev[0]) * (prev[1] - 0) / (prev[1] - d)
        prev = (t, d)
        if t_off is not None and d < -1e-6:
            break
    for _ in range(5):
        O.step()
    v_out = relvel(kind, a, b)
    e = -v_out / v_in
    en_target = en_bb if kind == "sphere-sphere" else en_bw
    res = dict(
        kind=kind,
        dt=dt,
        tc_over_dt=tc / dt,
        v_in=abs(v_in),
        e_measured=e,
        e_target=en_target,
        e_rel_err=(e - en_target) / en_target,
        contact_duration=(t_off - t_on) if (t_on is not None and t_off is not None) else None,
        steps_with_contact=nstep_contact,
        min_normal_force_on_b=fmin,
        phys=phys,
    )
    if res["contact_duration"] is not None:
        res["tc_rel_err"] = (res["contact_duration"] - tc) / tc
    return res


results = []
NPHASE = int(os.environ.get("GF_NPHASE", "8"))
setup("sphere-sphere", 1e-6, 1.0)
pwave = utils.PWaveTimeStep()
divs = [10, 20, 50, 100, tc / 1.23e-6, tc / (0.3 * pwave), 1000]
if os.environ.get("GF_DIVS"):  # granflow's bench_peers: only the tc/dt values it reports
    divs = [float(x) for x in os.environ["GF_DIVS"].split(",")]
for kind in ("sphere-sphere", "sphere-facet"):
    for div in divs:
        dt = tc / div
        for k in range(NPHASE):
            # shift the initial gap by a fraction of one step of travel so contact starts at a different phase
            gap = 2e-6 + (k / NPHASE) * 1.0 * dt
            results.append(collide(kind, dt, 1.0))
            results[-1]["phase"] = k / NPHASE
            print(json.dumps(results[-1]), flush=True)
json.dump(
    dict(
        tc=tc,
        en_bb=en_bb,
        en_bw=en_bw,
        et=et_bb,
        rho=rho,
        radius=r,
        PWaveTimeStep=pwave,
        nphase=NPHASE,
        note="v_in = 1 m/s; each dt repeated with NPHASE initial gaps shifted by k/NPHASE of one step of travel",
        results=results,
    ),
    open(os.path.join(here, "collision_results.json"), "w"),
    indent=1,
)
