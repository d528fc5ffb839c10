"""Numba kernels of the DEM step: velocity Verlet with a linear spring-dashpot contact law.

One step (``granflow.dem._simulate.Engine.step``; between rebuilds the steps loop in
compiled code, :func:`advance`)::

    drift:  v += dt/2 (f/m + g); w += dt/2 T/I; x += dt v     (per bead)
    [rebuild the neighbour list if a bead moved more than skin/2]
    [split the near list again if a bead may have moved near_gap/2 since its split]
    pairs:  per chunk of beads: pass 1 (branch-free) the distance of every near entry
            (i, j) (split_near: the list entries within near_gap, the only ones that
            can touch) and the selection of those that touch or are flagged; pass 2 the
            contact law of the selected entries (frictional: branch-free, vectorised);
            pass 3 the write-back and the sums per bead, in entry order
    finish: the chunks' spills; the drum and wall contacts of the beads near them;
            v += dt/2 (f/m + g); w += dt/2 T/I, and in a run the next step's drift

Springs integrate the half-step velocities (the exact displacement of the drift); the
dashpots use the predicted end-of-step velocities ``v + dt a`` (``drift`` writes them), which
makes the dashpot second order: with the half-step velocity (LAMMPS's ``fix nve/sphere``)
the contact is ~0.8 % short at tc/dt = 50. The dashpot force jumps at the instants a
contact starts and ends; ``_onset_weight`` and ``_separation_damping`` give those steps
the impulse of the part of the step actually in contact. Together: restitution within
0.2 % and contact duration within 0.05 % of the two-body answer at tc/dt = 50
(``benchmarks/bench_dem.py``). Each contact is computed once (half list). The beads are
cut into a fixed number of chunks (``Engine.chunks``, by entry count; their number is the
run's, ``_simulate.chunk_count`` of the bead count, kept in the checkpoint); a chunk is
one unit of parallel work and owns the forces of its beads; the forces on second beads
beyond its range (a thin layer, the beads being in cell order) go to its spill buffer,
added in chunk order: the results are the same bit for bit whatever the number of threads
and whatever the machine (``NUMBA_NUM_THREADS``), without atomics or a serial reduction.

Indices are unsigned (``uint32`` lists, ``uint64`` loop counters) in the pair kernels:
numba adds a negative-index wraparound to every access with a signed index it cannot
prove non-negative, which cost pass 1 ~1.8x. Measured levers: ``docs/benchmarks/dem.rst``.

Sign conventions (:doc:`/science`, the contact model): for the pair (i, j),
``n = (x_j - x_i)/|x_j - x_i|``, overlap ``delta = R_i + R_j - |x_j - x_i|``, contact-point
velocity of j relative to i ``v_c = v_j - v_i + n x (R_i w_i + R_j w_j)``. The normal force on j is
``(kn delta - gamma_n v_c.n) n``; the tangential spring ``xi_t`` integrates ``-v_t`` and
the tangential force on j is ``kt xi_t - gamma_t v_t``, capped at ``mu |f_n|`` with the
spring rescaled to match the cap (consistent sliding). Stored per entry: ``fpair`` = the
force on i (``-(f_n n + f_t)``, for the snapshot's contact list); with
``c = -(n x f_t)`` the torque on i is ``R_i c`` and on j ``R_j c``. A wall is body j with
infinite mass, zero radius and the velocity of its surface (the drum: ``Omega y x r``).

Contact flags (``touch``): 0 apart, 1 in contact, 2 the step in which a contact ended;
that step still carries the dashpot's share of the last step (``_separation_damping``), so
it is listed with the contacts of a snapshot, and the force per bead is exactly the sum of
the listed contact forces.

Model only what the scene needs: frictionless bead-bead contacts use a separate kernel
with no tangential terms, history or torques; without friction anywhere there are no
angular velocities at all (zero-length arrays, no rotation work); the drum and flat-wall
terms are skipped when the scene has none (branches on the drum radius and the wall
count, outside the pair loop). Gravity is a constant added per bead (free when zero).
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir as llvm_ir
from numba import njit, prange, types
from numba.extending import intrinsic

TWO_SEVENTHS = 2.0 / 7.0
TINY = 1e-300  # a safe denominator for the lanes a select discards


@njit(cache=True)
def _onset_weight(was, delta, vn, dt):
    """Weight of the dashpot in the first step of a contact.

    The dashpot force jumps from 0 to gamma v at the instant of contact, which falls
    anywhere inside a step: applied as a whole step it makes the restitution depend on
    that phase by ~|ln e| dt/tc. Weighting the first step's dashpot by ``s + 1/2``
    (``s``: the fraction of the step in contact, from the overlap and its rate) gives the
    impulse of the kick window exactly; :func:`_separation_damping` does the same at the
    end. Together they bring the restitution error at tc/dt = 50 from 1.4 % to 0.4 %.
    """
    if was == 1:
        return 1.0
    rate = -vn * dt
    if rate <= 0.0:
        return 1.0
    s = delta / rate
    if s > 1.0:
        s = 1.0
    return s + 0.5


@njit(cache=True)
def _separation_damping(delta, vn, vnp, gf, dt):
    """Mass-free normal force of the step in which a contact ended (overlap delta <= 0).

    The contact lasted a fraction ``u`` of the step; the dashpot force of the last
    contact step was applied for half a step beyond the step's midpoint only if u > 1/2:
    this term adds (or removes) the difference, ``-gamma vn (u - 1/2)``.
    """
    rate = vn * dt
    if rate <= 0.0:
        return 0.0
    u = (delta + rate) / rate
    if u < 0.0:
        u = 0.0
    if u > 1.0:
        u = 1.0
    return -gf * vnp * (u - 0.5)


@njit(cache=True)
def _worst(disp):
    """The largest squared displacement (0 for none); a NaN (a blown-up run) comes out as
    inf, not skipped."""
    worst = 0.0
    for i in range(disp.shape[0]):
        d2 = disp[i]
        if d2 != d2:
            return np.inf
        if d2 > worst:
            worst = d2
    return worst


@njit(parallel=True, cache=True)
def drift(beads, params):
    """First half kick and drift. Returns the largest squared displacement since x_ref.

    Also the predicted end-of-step velocities ``vp = v + dt a`` (``wp`` likewise) that
    the dashpots use: damping with the half-step velocity lags by dt/2 and shortens the
    contact by ~0.8 % at tc/dt = 50; with the prediction the error is second order.

    ``beads`` (:class:`~granflow.dem._state.Beads`) is updated in place; ``params``
    (:class:`~granflow.dem._state.Params`) gives dt and gravity.
    """
    x, v, w, vp, wp, f, tq, x_ref = (
        beads.x,
        beads.v,
        beads.w,
        beads.vp,
        beads.wp,
        beads.f,
        beads.tq,
        beads.x_ref,
    )
    inv_m = beads.inv_m
    inv_i = beads.inv_i
    g = params.g
    dt = params.dt
    n = x.shape[0]
    h = 0.5 * dt
    rot = w.shape[0] == n
    disp = np.empty(n)
    for i in prange(n):
        im = inv_m[i]
        d2 = 0.0
        for a in range(3):
            acc = h * (f[i, a] * im + g[a])
            va = v[i, a] + acc
            v[i, a] = va
            vp[i, a] = va + acc
            xa = x[i, a] + dt * va
            x[i, a] = xa
            dd = xa - x_ref[i, a]
            d2 += dd * dd
        disp[i] = d2
        if rot:
            ii = inv_i[i]
            for a in range(3):
                dw = h * tq[i, a] * ii
                wa = w[i, a] + dw
                w[i, a] = wa
                wp[i, a] = wa + dw
    return _worst(disp)


@njit(inline="always", cache=True)
def _zero_rows(a, r0, r1):
    """``a[r0:r1] = 0`` for an (N, 3) array (unsigned rows: no wraparound code)."""
    for r in range(np.uint64(r0), np.uint64(r1)):
        a[r, 0] = 0.0
        a[r, 1] = 0.0
        a[r, 2] = 0.0


@njit(fastmath=True, error_model="numpy", inline="always", cache=True)
def _contact_velocity(v, w, i, j, ri, rj, nx, ny, nz):
    """``v_c = v_j - v_i + n x (R_i w_i + R_j w_j)`` and its normal part ``v_c . n``."""
    sx = ri * w[i, 0] + rj * w[j, 0]
    sy = ri * w[i, 1] + rj * w[j, 1]
    sz = ri * w[i, 2] + rj * w[j, 2]
    vcx = v[j, 0] - v[i, 0] + (ny * sz - nz * sy)
    vcy = v[j, 1] - v[i, 1] + (nz * sx - nx * sz)
    vcz = v[j, 2] - v[i, 2] + (nx * sy - ny * sx)
    return vcx, vcy, vcz, vcx * nx + vcy * ny + vcz * nz


@njit(fastmath=True, error_model="numpy", inline="always", cache=True)
def _separation(x, i, j, period, half):
    """``x_j - x_i`` with the minimum image along the periodic y axis (``period`` 0: not
    periodic; ``half = period / 2``). Branch-free (selects), so that it vectorises inside
    the frictional contact pass; a shift at most once, so the same values as an if-elif."""
    dx = x[j, 0] - x[i, 0]
    dy = x[j, 1] - x[i, 1]
    dz = x[j, 2] - x[i, 2]
    dy = dy - period if (period > 0.0) & (dy > half) else dy
    dy = dy + period if (period > 0.0) & (dy < -half) else dy
    return dx, dy, dz


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (LLVM's ``llvm.fma.f64``): the contraction written out,
    so that a loop without ``fastmath`` gives the bits of the contracted scalar code."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        f64 = llvm_ir.DoubleType()
        fn = builder.module.declare_intrinsic(
            "llvm.fma", [f64], llvm_ir.FunctionType(f64, [f64, f64, f64])
        )
        return builder.call(fn, args)

    return sig, codegen


@njit(inline="always", cache=True)
def _distance2(dx, dy, dz):
    """The squared length of (dx, dy, dz), as the fastmath scalar pass 1 computed it
    (LLVM reassociated and contracted it to ``fma(dy, dy, fma(dz, dz, dx * dx))``):
    written out, the bits no longer depend on what the compiler does with the loop."""
    return _fma(dy, dy, _fma(dz, dz, dx * dx))


@njit(error_model="numpy", cache=True)
def _select(x, rad, near_k, near_i, near_j, touch, period, q0, q1, selk, gd):
    """Pass 1 over the near entries ``q0:q1``: the entries that touch or touched
    compacted into ``selk[q0:m]``, with their squared distance ``gd`` (minimum image).
    Returns m. Only the near list is scanned (:func:`split_near`): no other entry can
    touch, so the selection is that of a scan of every entry, in the same order. The
    contact passes recompute the separation vector of the selected entries from ``x``
    (the same subtractions, so the same bits).

    Two loops: the distances and flags of every near entry (independent iterations,
    written into ``gd`` and ``selk`` themselves), then their compaction in place (the
    write index never passes the read index). 0.68x the time of one scalar loop with
    the compaction's loop-carried store index in it, and without ``fastmath`` (the
    contraction written out, :func:`_distance2`) the same bits compiled or cached.
    """
    half = 0.5 * period
    for q in range(np.uint64(q0), np.uint64(q1)):
        k = near_k[q]
        i = near_i[q]
        j = near_j[q]
        dx, dy, dz = _separation(x, i, j, period, half)
        rs = rad[i] + rad[j]
        d2 = _distance2(dx, dy, dz)
        gd[q] = d2
        selk[q] = np.uint32((d2 < rs * rs) | (touch[k] != 0))
    m = np.uint64(q0)
    for q in range(np.uint64(q0), np.uint64(q1)):
        keep = selk[q]
        d2 = gd[q]
        selk[m] = near_k[q]
        gd[m] = d2
        m += np.uint64(keep)
    return m


#: the split's margin on gap / 2: the displacement test and the gap test are rounded, so
#: the list is split again a little before a bead has moved gap / 2 (1e-6 relative is
#: far above the ~1e-16 of their rounding)
NEAR_MARGIN = 1.0 - 1e-6


@njit(error_model="numpy", cache=True)
def _near_entries(x, rad, owner, nbr, touch, period, gap, e0, e1, near_k, near_i, near_j):
    """The near entries among ``e0:e1`` (:func:`split_near`), compacted into
    ``near_*[e0:m]``; returns m. Two loops as :func:`_select`: the flags into ``near_k``,
    then their compaction in place."""
    half = 0.5 * period
    for k in range(np.uint64(e0), np.uint64(e1)):
        i = owner[k]
        j = nbr[k]
        dx, dy, dz = _separation(x, i, j, period, half)
        reach = rad[i] + rad[j] + gap
        d2 = _distance2(dx, dy, dz)
        near_k[k] = np.uint32((d2 < reach * reach) | (touch[k] != 0))
    m = np.uint64(e0)
    for k in range(np.uint64(e0), np.uint64(e1)):
        keep = near_k[k]
        near_k[m] = k
        near_i[m] = owner[k]
        near_j[m] = nbr[k]
        m += np.uint64(keep)
    return m


@njit(parallel=True, error_model="numpy", cache=True)
def split_near(beads, params, nlist, pstate, chunking, near):
    """Make the near list (:class:`~granflow.dem._state.NearList`) from the list.

    Per chunk, in list order: the entries whose squared distance is below
    ``(R_i + R_j + gap)**2`` or whose flag is set. An entry left out had its surfaces
    ``gap`` apart or more, so it cannot touch until one of its beads has moved
    ``gap / 2``: :func:`advance` bounds what any bead has moved since the split (the sum
    of each step's largest displacement, from :func:`finish`) and splits again before
    that reaches ``gap / 2`` (less :data:`NEAR_MARGIN`). With ``gap = inf`` every entry
    is near (the scan of the whole list). No ``fastmath``: it would assume ``gap`` finite.
    """
    x, rad, period = beads.x, beads.rad, params.period
    start, owner, nbr, touch = nlist.start, nlist.owner, nlist.nbr, pstate.touch
    chunks = chunking.bounds
    # one assignment a field: unpacked as a tuple (a, b = g.a, g.b), the writes to
    # near_end were lost in this parallel function (numba 0.68.1; numba issue #7135,
    # writes through a namedtuple's array in a parallel loop; caught by test_near_list)
    near_k = near.k
    near_i = near.i
    near_j = near.j
    near_end = near.end
    gap = near.gap
    nchunk = chunks.shape[0] - 1
    for c in prange(nchunk):
        e0 = start[chunks[c]]
        e1 = start[chunks[c + 1]]
        near_end[c] = _near_entries(
            x, rad, owner, nbr, touch, period, gap, e0, e1, near_k, near_i, near_j
        )


@njit(parallel=True, fastmath=True, error_model="numpy", cache=True)
def pairs_frictionless(beads, params, nlist, near, pstate, chunking, scratch, store):
    """Normal forces only (bead-bead friction zero): no history, no torques.

    Groups (``granflow.dem._state``): ``beads`` (``f`` written), ``params``, ``nlist``
    (the list), ``near`` (its near entries, :func:`split_near`), ``pstate`` (flags
    ``touch`` and ``fpair`` written), ``chunking`` (the chunks and their spill buffers,
    written), ``scratch`` (pass 1's rows).

    The beads are cut into fixed chunks ``chunks`` (by entry count; their number is the
    run's, independent of the thread count and the machine), one unit of parallel work each. Chunk c owns the forces of its beads
    ``chunks[c]:chunks[c+1]`` and accumulates them in ``f`` directly; the forces on second
    beads beyond its range (a thin layer: the beads are in cell order) go to its spill
    buffer ``spill_f[spill_off[c]:spill_off[c+1]]`` (bead ``chunks[c+1] + s``), which
    :func:`finish` adds in chunk order: no races, and the same sums whatever the number of
    threads. ``f`` of the pair forces is complete after :func:`finish`.

    Two passes per chunk: :func:`_select` (branch-free, over the chunk's near entries,
    ``near``: :func:`split_near`) compacts the entries that touch or are flagged; the
    second computes those contacts in entry order. The pair
    force on the first bead is written to ``fpair`` only with ``store`` (a snapshot's
    contact list; entries listed then were all written in that step).
    """
    # the groups as local arrays (the loops below, and their parallel region, see plain
    # arrays: the compiled loops are those of the positional version)
    x, v, vp, f, rad, mass = beads.x, beads.v, beads.vp, beads.f, beads.rad, beads.mass
    period, coef, no_tension, dt = params.period, params.coef, params.no_tension, params.dt
    start, owner, nbr = nlist.start, nlist.owner, nlist.nbr
    near_k = near.k  # (one assignment a field, as in split_near)
    near_i = near.i
    near_j = near.j
    near_end = near.end
    fpair, touch = pstate.fpair, pstate.touch
    chunks, spill_off, spill_f = chunking.bounds, chunking.spill_off, chunking.spill_f
    selk, gd = scratch.selk, scratch.gd
    half = 0.5 * period
    kf = coef[0]
    gf = coef[1]
    nchunk = chunks.shape[0] - 1
    for c in prange(nchunk):
        i0 = chunks[c]
        i1 = chunks[c + 1]
        s0 = spill_off[c]
        _zero_rows(f, i0, i1)  # the chunk's own beads and its spill
        _zero_rows(spill_f, s0, spill_off[c + 1])
        e0 = start[i0]
        m = _select(x, rad, near_k, near_i, near_j, touch, period, e0, near_end[c], selk, gd)
        for q in range(np.uint64(e0), m):
            k = selk[q]
            i = owner[k]
            j = nbr[k]
            d2 = gd[q]
            rs = rad[i] + rad[j]
            was = touch[k]
            if d2 >= rs * rs and was != 1:
                if was == 2:  # apart entries keep zero forces: write only on the change
                    touch[k] = 0
                    fpair[k, 0] = 0.0
                    fpair[k, 1] = 0.0
                    fpair[k, 2] = 0.0
                continue
            dx, dy, dz = _separation(x, i, j, period, half)
            d = math.sqrt(d2)
            inv = 1.0 / d
            nx = dx * inv
            ny = dy * inv
            nz = dz * inv
            mi = mass[i]
            mj = mass[j]
            meff = mi * mj / (mi + mj)
            vn = (v[j, 0] - v[i, 0]) * nx + (v[j, 1] - v[i, 1]) * ny + (v[j, 2] - v[i, 2]) * nz
            vnp = (
                (vp[j, 0] - vp[i, 0]) * nx + (vp[j, 1] - vp[i, 1]) * ny + (vp[j, 2] - vp[i, 2]) * nz
            )
            delta = rs - d
            if delta > 0.0:
                wd = _onset_weight(was, delta, vn, dt)
                fn = meff * (kf * delta - gf * vnp * wd)
                touch[k] = 1
            else:
                # (no-tension: the force already reached zero before the overlap did)
                fn = 0.0 if no_tension else meff * _separation_damping(delta, vn, vnp, gf, dt)
                touch[k] = 2
            if no_tension and fn < 0.0:
                fn = 0.0
            fx = fn * nx
            fy = fn * ny
            fz = fn * nz
            if store:
                fpair[k, 0] = -fx
                fpair[k, 1] = -fy
                fpair[k, 2] = -fz
            f[i, 0] -= fx
            f[i, 1] -= fy
            f[i, 2] -= fz
            if j < i1:
                f[j, 0] += fx
                f[j, 1] += fy
                f[j, 2] += fz
            else:
                sj = np.uint64(s0 + j - i1)
                spill_f[sj, 0] += fx
                spill_f[sj, 1] += fy
                spill_f[sj, 2] += fz


@njit(parallel=True, fastmath=True, error_model="numpy", cache=True)
def pairs_frictional(beads, params, nlist, near, pstate, chunking, scratch, store):
    """Normal and tangential forces with spring history and the Coulomb cap.

    Chunks, spill buffers (forces ``spill_f``, torques ``spill_t``) and ``store`` as in
    :func:`pairs_frictionless`; ``tq`` is complete after :func:`finish`. Three passes per
    chunk: pass 1 (scalar, branch-free, :func:`_select`) compacts the near entries that
    touch or are flagged into ``selk``; pass 2 recomputes their geometry (the same
    operations as pass 1) and computes their contact law without branches (every case a
    select),
    so that LLVM vectorises it (SIMD gathers of the bead data) into the per-contact
    results ``of*`` (force on the first bead), ``oc*`` (``c`` below), ``oh*`` (spring) and
    ``otc`` (flag); pass 3 writes them back and adds them to the beads, in entry order.
    The scratch arrays are distinct arrays (no views of each other inside the kernel:
    numba then marks them non-aliasing, which the vectoriser needs). Pass 2 with SIMD:
    0.85x the time of the branchy scalar contact loop. Pass 2 takes the squared distance
    from pass 1 (``gd``) rather than recomputing it: its sum of squares, contracted into
    FMAs differently by the vector body and the scalar remainder, made the bits depend on
    the compilation.

    Groups as in :func:`pairs_frictionless`; ``beads.tq`` and ``pstate.hist`` are
    written too.
    """
    # the groups as local arrays (the contact pass below then vectorises as with
    # positional arguments: measured in docs/benchmarks/dem.rst)
    x, v, w, vp, wp = beads.x, beads.v, beads.w, beads.vp, beads.wp
    f, tq, rad, mass = beads.f, beads.tq, beads.rad, beads.mass
    period, coef, no_tension, dt = params.period, params.coef, params.no_tension, params.dt
    start, owner, nbr = nlist.start, nlist.owner, nlist.nbr
    near_k = near.k  # (one assignment a field, as in split_near)
    near_i = near.i
    near_j = near.j
    near_end = near.end
    hist, fpair, touch = pstate.hist, pstate.fpair, pstate.touch
    chunks, spill_off = chunking.bounds, chunking.spill_off
    spill_f, spill_t = chunking.spill_f, chunking.spill_t
    selk, gd = scratch.selk, scratch.gd
    half = 0.5 * period
    ofx, ofy, ofz, ocx, ocy, ocz = (
        scratch.ofx,
        scratch.ofy,
        scratch.ofz,
        scratch.ocx,
        scratch.ocy,
        scratch.ocz,
    )
    ohx, ohy, ohz, otc = scratch.ohx, scratch.ohy, scratch.ohz, scratch.otc
    kf = coef[0]
    gf = coef[1]
    ktf = coef[2]
    gtf = coef[3]
    mu = coef[4]
    nchunk = chunks.shape[0] - 1
    for c in prange(nchunk):
        i0 = chunks[c]
        i1 = chunks[c + 1]
        s0 = spill_off[c]
        _zero_rows(f, i0, i1)  # the chunk's own beads and its spill
        _zero_rows(tq, i0, i1)
        _zero_rows(spill_f, s0, spill_off[c + 1])
        _zero_rows(spill_t, s0, spill_off[c + 1])
        e0 = np.uint64(start[i0])
        # pass 1 (branch-free): the near entries that touch or are flagged, compacted
        m = _select(x, rad, near_k, near_i, near_j, touch, period, e0, near_end[c], selk, gd)
        # pass 2 (branch-free, SIMD): the contact law of the selected entries; their
        # geometry recomputed (the same operations as pass 1's) costs less than pass 1
        # storing it for every entry
        for q in range(e0, m):
            k = selk[q]
            i = owner[k]
            j = nbr[k]
            ri = rad[i]
            rj = rad[j]
            dx, dy, dz = _separation(x, i, j, period, half)
            d = math.sqrt(gd[q])
            inv = 1.0 / d
            nx = dx * inv
            ny = dy * inv
            nz = dz * inv
            mi = mass[i]
            mj = mass[j]
            meff = mi * mj / (mi + mj)
            # contact-point velocity of j relative to i, at the half step (springs) and at
            # the predicted end of the step (dashpots)
            vcx, vcy, vcz, vn = _contact_velocity(v, w, i, j, ri, rj, nx, ny, nz)
            pcx, pcy, pcz, vnp = _contact_velocity(vp, wp, i, j, ri, rj, nx, ny, nz)
            delta = (ri + rj) - d
            was = touch[k]
            inside = delta > 0.0
            # first step of a contact: dashpot weight s + 1/2 (s: part of the step in contact)
            rate = -vn * dt
            wd = min(delta / max(rate, TINY), 1.0) + 0.5
            wd = 1.0 if (was == 1) | (rate <= 0.0) else wd
            fn = meff * (kf * delta - gf * vnp * wd)
            if no_tension:
                fn = max(fn, 0.0)
            # the step in which a contact ended: the dashpot's share of that step
            srate = vn * dt
            u = min(max((delta + srate) / max(srate, TINY), 0.0), 1.0)
            fsep = -gf * vnp * (u - 0.5) * meff
            fsep = 0.0 if (srate <= 0.0) | (was != 1) | no_tension else fsep
            fn = fn if inside else fsep
            vtx = vcx - vn * nx
            vty = vcy - vn * ny
            vtz = vcz - vn * nz
            ptx = pcx - vnp * nx
            pty = pcy - vnp * ny
            ptz = pcz - vnp * nz
            # spring: rotate onto the current tangent plane (keeping its length), integrate
            hx = hist[k, 0]
            hy = hist[k, 1]
            hz = hist[k, 2]
            h2 = hx * hx + hy * hy + hz * hz
            hn = hx * nx + hy * ny + hz * nz
            hx -= hn * nx
            hy -= hn * ny
            hz -= hn * nz
            p2 = hx * hx + hy * hy + hz * hz
            sc = math.sqrt(h2 / max(p2, TINY))
            sc = sc if p2 > 0.0 else 1.0
            hx = hx * sc - vtx * dt
            hy = hy * sc - vty * dt
            hz = hz * sc - vtz * dt
            mt = TWO_SEVENTHS * meff
            gtw = gtf * wd
            ftx = mt * (ktf * hx - gtw * ptx)
            fty = mt * (ktf * hy - gtw * pty)
            ftz = mt * (ktf * hz - gtw * ptz)
            cap = max(mu * fn, 0.0)
            ft2 = ftx * ftx + fty * fty + ftz * ftz
            slide = ft2 > cap * cap
            s = cap / math.sqrt(max(ft2, TINY))
            s = s if slide else 1.0
            ftx *= s
            fty *= s
            ftz *= s
            # spring consistent with the capped force: ft = mt (kt h - gt vt)
            inv_k = 1.0 / (mt * ktf)
            hx = (ftx + mt * gtw * ptx) * inv_k if slide else hx
            hy = (fty + mt * gtw * pty) * inv_k if slide else hy
            hz = (ftz + mt * gtw * ptz) * inv_k if slide else hz
            ftx = ftx if inside else 0.0
            fty = fty if inside else 0.0
            ftz = ftz if inside else 0.0
            ohx[q] = hx if inside else 0.0
            ohy[q] = hy if inside else 0.0
            ohz[q] = hz if inside else 0.0
            otc[q] = 1 if inside else (2 if was == 1 else 0)
            ofx[q] = -(fn * nx + ftx)
            ofy[q] = -(fn * ny + fty)
            ofz[q] = -(fn * nz + ftz)
            # c = -(n x ft): torque R_i c on i, R_j c on j
            ocx[q] = -(ny * ftz - nz * fty)
            ocy[q] = -(nz * ftx - nx * ftz)
            ocz[q] = -(nx * fty - ny * ftx)
        # pass 3: write back and scatter, in entry order
        for q in range(e0, m):
            k = selk[q]
            i = owner[k]
            j = nbr[k]
            hist[k, 0] = ohx[q]
            hist[k, 1] = ohy[q]
            hist[k, 2] = ohz[q]
            tc = otc[q]
            touch[k] = tc
            fix = ofx[q]
            fiy = ofy[q]
            fiz = ofz[q]
            if store:
                fpair[k, 0] = fix
                fpair[k, 1] = fiy
                fpair[k, 2] = fiz
            cx = ocx[q]
            cy = ocy[q]
            cz = ocz[q]
            ri = rad[i]
            rj = rad[j]
            f[i, 0] += fix
            f[i, 1] += fiy
            f[i, 2] += fiz
            tq[i, 0] += ri * cx
            tq[i, 1] += ri * cy
            tq[i, 2] += ri * cz
            if j < i1:
                f[j, 0] -= fix
                f[j, 1] -= fiy
                f[j, 2] -= fiz
                tq[j, 0] += rj * cx
                tq[j, 1] += rj * cy
                tq[j, 2] += rj * cz
            else:
                sj = np.uint64(s0 + j - i1)
                spill_f[sj, 0] -= fix
                spill_f[sj, 1] -= fiy
                spill_f[sj, 2] -= fiz
                spill_t[sj, 0] += rj * cx
                spill_t[sj, 1] += rj * cy
                spill_t[sj, 2] += rj * cz


@njit(cache=True)
def _wall_contact(
    delta,
    nx,
    ny,
    nz,
    lever,
    vwx,
    vwy,
    vwz,
    vx,
    vy,
    vz,
    wx,
    wy,
    wz,
    pvx,
    pvy,
    pvz,
    pwx,
    pwy,
    pwz,
    m,
    hist,
    ih,
    coef,
    rot,
    no_tension,
    dt,
    was,
):
    """Force on a bead by a wall (body j: infinite mass, surface velocity vw).

    Returns (fx, fy, fz, tx, ty, tz): force on the bead and torque about its centre.
    ``hist[ih]`` is the tangential spring of this bead-wall contact (when rot).
    """
    # v_c = v_w - v_i + R n x w_i
    sx = lever * wx
    sy = lever * wy
    sz = lever * wz
    vcx = vwx - vx + (ny * sz - nz * sy)
    vcy = vwy - vy + (nz * sx - nx * sz)
    vcz = vwz - vz + (nx * sy - ny * sx)
    # the wall's surface velocity and the spin are tangential by construction: leave them
    # out of the normal rate exactly (a smooth drum's speed then cannot act at all)
    vn = -(vx * nx + vy * ny + vz * nz)
    vnp = -(pvx * nx + pvy * ny + pvz * nz)
    wd = 1.0
    if delta > 0.0:
        wd = _onset_weight(was, delta, vn, dt)
        fn = m * (coef[0] * delta - coef[1] * vnp * wd)
    elif no_tension:  # the force reached zero before the overlap did: nothing to add
        fn = 0.0
    else:  # the step in which the contact ended
        fn = m * _separation_damping(delta, vn, vnp, coef[1], dt)
    if no_tension and fn < 0.0:
        fn = 0.0
    ftx = 0.0
    fty = 0.0
    ftz = 0.0
    if rot and delta > 0.0:
        vtx = vcx - vn * nx
        vty = vcy - vn * ny
        vtz = vcz - vn * nz
        # predicted contact velocity, for the dashpot
        qx = lever * pwx
        qy = lever * pwy
        qz = lever * pwz
        ptx = vwx - pvx + (ny * qz - nz * qy)
        pty = vwy - pvy + (nz * qx - nx * qz)
        ptz = vwz - pvz + (nx * qy - ny * qx)
        pn = ptx * nx + pty * ny + ptz * nz
        ptx -= pn * nx
        pty -= pn * ny
        ptz -= pn * nz
        hx = hist[ih, 0]
        hy = hist[ih, 1]
        hz = hist[ih, 2]
        h2 = hx * hx + hy * hy + hz * hz
        if h2 > 0.0:
            hn = hx * nx + hy * ny + hz * nz
            hx -= hn * nx
            hy -= hn * ny
            hz -= hn * nz
            p2 = hx * hx + hy * hy + hz * hz
            if p2 > 0.0:
                sc = math.sqrt(h2 / p2)
                hx *= sc
                hy *= sc
                hz *= sc
        hx -= vtx * dt
        hy -= vty * dt
        hz -= vtz * dt
        mt = TWO_SEVENTHS * m
        ktf = coef[2]
        gtf = coef[3] * wd
        ftx = mt * (ktf * hx - gtf * ptx)
        fty = mt * (ktf * hy - gtf * pty)
        ftz = mt * (ktf * hz - gtf * ptz)
        cap = coef[4] * fn if fn > 0.0 else 0.0
        ft2 = ftx * ftx + fty * fty + ftz * ftz
        if ft2 > cap * cap:
            s = cap / math.sqrt(ft2)
            ftx *= s
            fty *= s
            ftz *= s
            inv_k = 1.0 / (mt * ktf)
            hx = (ftx + mt * gtf * ptx) * inv_k
            hy = (fty + mt * gtf * pty) * inv_k
            hz = (ftz + mt * gtf * ptz) * inv_k
        hist[ih, 0] = hx
        hist[ih, 1] = hy
        hist[ih, 2] = hz
    fx = -(fn * nx + ftx)
    fy = -(fn * ny + fty)
    fz = -(fn * nz + ftz)
    # torque = (R n) x F = -R n x ft
    tx = -lever * (ny * ftz - nz * fty)
    ty = -lever * (nz * ftx - nx * ftz)
    tz = -lever * (nx * fty - ny * ftx)
    return fx, fy, fz, tx, ty, tz


@njit(inline="always", cache=True)
def _add_wall_force(i, slot, delta, fw, hist, touch, force, f, tq, rot):
    """Book a wall contact's result ``fw`` (force, torque): flag (1 touching, 2 the step it
    ended, whose spring is then dropped), the contact force, and the bead's sums."""
    touch[slot] = 1 if delta > 0.0 else 2
    if delta <= 0.0 and rot:
        hist[slot, 0] = 0.0
        hist[slot, 1] = 0.0
        hist[slot, 2] = 0.0
    force[slot, 0] = fw[0]
    force[slot, 1] = fw[1]
    force[slot, 2] = fw[2]
    f[i, 0] += fw[0]
    f[i, 1] += fw[1]
    f[i, 2] += fw[2]
    if rot:
        tq[i, 0] += fw[3]
        tq[i, 1] += fw[4]
        tq[i, 2] += fw[5]


@njit(inline="always", cache=True)
def _end_wall_contact(slot, hist, touch, rot):
    """A bead apart from a wall: no flag, no spring."""
    touch[slot] = 0
    if rot:
        hist[slot, 0] = 0.0
        hist[slot, 1] = 0.0
        hist[slot, 2] = 0.0


@njit(cache=True)
def drum_shell(x, rad, radius, margin, touch):
    """The beads that can touch the drum (inner radius ``radius``) while no bead moves more
    than ``margin`` from ``x``, and those flagged (``touch``): :func:`finish` visits only
    these for drum contacts (the others do nothing there: the same results, bit for bit).
    Built with the neighbour list at ``x`` with ``margin`` = the skin (a bead moves at most
    half the skin before the next rebuild; from a checkpoint's ``x``, at most the skin)."""
    n = x.shape[0]
    out = np.empty(n, np.uint32)
    m = 0
    for i in range(n):
        inner = radius - rad[i] - margin
        r2 = x[i, 0] * x[i, 0] + x[i, 2] * x[i, 2]
        if inner <= 0.0 or r2 > inner * inner or touch[i] != 0:
            out[m] = i
            m += 1
    return out[:m].copy()


@njit(parallel=True, cache=True)
def finish(beads, params, chunking, drum, walls, omega, kick, drift_next):
    """Gather pair forces per bead (fixed order), add drum and flat-wall contacts, kick.

    Groups (``granflow.dem._state``): ``beads`` (updated), ``params``, ``chunking`` (the
    spills to add), ``drum`` (:class:`~granflow.dem._state.DrumState`; its contacts
    updated) turning at ``omega`` [rad s-1] in this step, ``walls`` (likewise).
    ``drum.radius <= 0`` means no drum; no rows in ``walls.p`` means no flat walls.
    ``w.shape[0] == 0`` means no rotations (frictionless scene). With ``kick`` False the
    forces are computed but the velocities left alone (the initial force evaluation).
    ``f`` and ``tq`` hold the pair kernel's sums; the spill buffers of the chunks
    (:func:`pairs_frictionless`) are added in chunk order.

    With ``drift_next`` (needs ``kick``) the next step's :func:`drift` follows per bead in
    the same pass (the same operations in the same order, so the same bits; one pass over
    the beads and one parallel region fewer per step), and the largest squared
    displacement since ``x_ref`` (as :func:`drift` returns it) and the largest squared
    displacement of this drift (for the near list, :func:`advance`) are returned (else
    0, 0).
    """
    x, v, w, vp, wp, f, tq, x_ref = (
        beads.x,
        beads.v,
        beads.w,
        beads.vp,
        beads.wp,
        beads.f,
        beads.tq,
        beads.x_ref,
    )
    rad, mass, inv_m, inv_i = beads.rad, beads.mass, beads.inv_m, beads.inv_i
    g, dt, no_tension, fric_pairs = params.g, params.dt, params.no_tension, params.fric_pairs
    chunks, spill_off = chunking.bounds, chunking.spill_off
    spill_f, spill_t = chunking.spill_f, chunking.spill_t
    drum_radius, drum_coef, drum_hist = drum.radius, drum.coef, drum.hist
    drum_touch, drum_force, shell = drum.touch, drum.force, drum.shell
    wall_p, wall_n, wall_coef = walls.p, walls.n, walls.coef
    wall_hist, wall_touch, wall_force = walls.hist, walls.touch, walls.force
    n = x.shape[0]
    h = 0.5 * dt
    rot = w.shape[0] == n
    pair_torques = rot and fric_pairs
    nchunk = chunks.shape[0] - 1
    nwall = wall_p.shape[0]
    # the chunks' spills (a thin layer of beads after each chunk), in chunk order
    for ch in range(nchunk):
        b = chunks[ch + 1]
        s0 = spill_off[ch]
        for s in range(spill_off[ch + 1] - s0):
            for a in range(3):
                f[b + s, a] += spill_f[s0 + s, a]
            if pair_torques:
                for a in range(3):
                    tq[b + s, a] += spill_t[s0 + s, a]
    # drum and flat walls: only the beads near them do anything (a separate loop: the
    # kick below then runs as a tight loop, 0.75x the time of one fused loop); with the
    # drum alone, only the beads of its shell are visited (the loop over every bead cost
    # ~12 % of the step of the scaled drum)
    only_shell = drum_radius > 0.0 and nwall == 0 and not (rot and not pair_torques)
    n_bound = n if (drum_radius > 0.0 or nwall > 0 or (rot and not pair_torques)) else 0
    if only_shell:
        n_bound = shell.shape[0]
    for q in prange(n_bound):
        i = np.int64(shell[q]) if only_shell else np.int64(q)
        ri = rad[i]
        if rot and not pair_torques:  # (no pair torques: the boundaries' only)
            tq[i, 0] = 0.0
            tq[i, 1] = 0.0
            tq[i, 2] = 0.0
        xi = x[i, 0]
        yi = x[i, 1]
        zi = x[i, 2]
        inner = drum_radius - ri
        # (far from the drum and not flagged: nothing to do, its spring and flag are zero)
        near_drum = drum_radius > 0.0 and (
            xi * xi + zi * zi > (1.0 - 1e-9) * inner * inner or inner <= 0.0 or drum_touch[i] != 0
        )
        if not near_drum and nwall == 0:
            continue
        wx = 0.0
        wy = 0.0
        wz = 0.0
        pwx = 0.0
        pwy = 0.0
        pwz = 0.0
        if rot:
            wx = w[i, 0]
            wy = w[i, 1]
            wz = w[i, 2]
            pwx = wp[i, 0]
            pwy = wp[i, 1]
            pwz = wp[i, 2]
        if near_drum:
            r = math.sqrt(xi * xi + zi * zi)
            delta = r + ri - drum_radius
            was = drum_touch[i]
            if (delta > 0.0 or was == 1) and r > 0.0:
                nx = xi / r
                nz = zi / r
                # contact point on the drum surface, its velocity Omega y x c = Omega (cz, 0, -cx)
                cx = drum_radius * nx
                cz = drum_radius * nz
                fw = _wall_contact(
                    delta,
                    nx,
                    0.0,
                    nz,
                    ri,
                    omega * cz,
                    0.0,
                    -omega * cx,
                    v[i, 0],
                    v[i, 1],
                    v[i, 2],
                    wx,
                    wy,
                    wz,
                    vp[i, 0],
                    vp[i, 1],
                    vp[i, 2],
                    pwx,
                    pwy,
                    pwz,
                    mass[i],
                    drum_hist,
                    i,
                    drum_coef,
                    rot,
                    no_tension,
                    dt,
                    was,
                )
                _add_wall_force(i, i, delta, fw, drum_hist, drum_touch, drum_force, f, tq, rot)
            else:
                _end_wall_contact(i, drum_hist, drum_touch, rot)
        for wk in range(nwall):
            px = wall_p[wk, 0]
            py = wall_p[wk, 1]
            pz = wall_p[wk, 2]
            qx = wall_n[wk, 0]
            qy = wall_n[wk, 1]
            qz = wall_n[wk, 2]
            dist = (xi - px) * qx + (yi - py) * qy + (zi - pz) * qz
            delta = ri - dist
            slot = i * nwall + wk
            was = wall_touch[slot]
            if (delta > 0.0 or was == 1) and dist > 0.0:
                fw = _wall_contact(
                    delta,
                    -qx,
                    -qy,
                    -qz,
                    ri,
                    0.0,
                    0.0,
                    0.0,
                    v[i, 0],
                    v[i, 1],
                    v[i, 2],
                    wx,
                    wy,
                    wz,
                    vp[i, 0],
                    vp[i, 1],
                    vp[i, 2],
                    pwx,
                    pwy,
                    pwz,
                    mass[i],
                    wall_hist,
                    slot,
                    wall_coef[wk],
                    rot,
                    no_tension,
                    dt,
                    was,
                )
                _add_wall_force(i, slot, delta, fw, wall_hist, wall_touch, wall_force, f, tq, rot)
            else:
                _end_wall_contact(slot, wall_hist, wall_touch, rot)
    # kick (and the next step's drift, the same operations as drift())
    # the largest squared displacements as max reductions of the loop (exact in any order;
    # a NaN counts as inf): no serial pass over the beads afterwards
    worst = 0.0
    step2 = 0.0
    n_kick = n if kick else 0
    for i in prange(n_kick):
        im = inv_m[i]
        d2 = 0.0
        ds2 = 0.0
        for a in range(3):
            acc = h * (f[i, a] * im + g[a])
            va = v[i, a] + acc
            if drift_next:
                va += acc
                vp[i, a] = va + acc
                xo = x[i, a]
                xa = xo + dt * va
                x[i, a] = xa
                dd = xa - x_ref[i, a]
                d2 += dd * dd
                ds = xa - xo  # this step's displacement (the difference is exact to 1 ulp)
                ds2 += ds * ds
            v[i, a] = va
        if d2 != d2:
            d2 = np.inf
        if ds2 != ds2:
            ds2 = np.inf
        worst = max(worst, d2)
        step2 = max(step2, ds2)
        if rot:
            ii = inv_i[i]
            for a in range(3):
                dw = h * tq[i, a] * ii
                wa = w[i, a] + dw
                if drift_next:
                    wa += dw
                    wp[i, a] = wa + dw
                w[i, a] = wa
    return worst, step2


@njit(cache=True)
def _omega_at(step, rpm, rpm_final, ramp_steps):
    """The drum's angular velocity [rad s-1] at a step (``Drum.omega_at``, same operations);
    ``rpm_final`` NaN: no ramp."""
    r = rpm
    if rpm_final == rpm_final:
        s = min(max(step / ramp_steps, 0.0), 1.0)
        r = rpm + (rpm_final - rpm) * s
    return r * 2.0 * math.pi / 60.0


@njit(cache=True)
def advance(
    n_steps,
    step0,
    half_skin2,
    d2,
    moved,
    beads,
    params,
    nlist,
    near,
    pstate,
    chunking,
    scratch,
    drum,
    walls,
):
    """Up to ``n_steps`` steps (pairs, then kick + next drift), from step ``step0``.

    The step loop of ``Engine.step`` in compiled code (no interpreter work per step: it
    was ~5 % of the step at one thread). The drift of the first step is done and its
    displacement ``d2`` checked by the caller; the loop returns to the caller before a
    step whose neighbour list is no longer valid (a bead moved more than half the skin,
    or a NaN). Before a step in which a bead may have moved ``near.gap / 2`` since the
    near list was split (``moved``: the sum of each step's largest displacement since
    then, a bound on any bead's; the caller's is that of the drift done), the near list
    is split again (:func:`split_near`). The per-contact forces are stored in the last
    step of the call. The groups are those of :func:`pairs_frictional` and
    :func:`finish`.

    Returns
    -------
    steps : int
        Steps taken.
    d2 : float
        Largest squared displacement since the list was built, after the last step's
        drift (0 when the last step of the call was taken: its drift is not done).
    moved : float
        ``moved`` (as given) after the last step's drift: the bound on the distance any
        bead has moved since the near list was split [m].
    """
    fric_pairs = params.fric_pairs
    half_gap = 0.5 * near.gap * NEAR_MARGIN
    s = 0
    while s < n_steps:
        if s > 0 and not d2 <= half_skin2:  # (NaN fails the test too)
            break
        if not moved <= half_gap:
            split_near(beads, params, nlist, pstate, chunking, near)
            moved = 0.0
        last = s + 1 == n_steps
        if fric_pairs:
            pairs_frictional(beads, params, nlist, near, pstate, chunking, scratch, last)
        else:
            pairs_frictionless(beads, params, nlist, near, pstate, chunking, scratch, last)
        omega = 0.0
        if drum.radius > 0.0:
            omega = _omega_at(step0 + s + 1, drum.rpm, drum.rpm_final, drum.ramp_steps)
        d2, step2 = finish(beads, params, chunking, drum, walls, omega, True, not last)
        # (each bead moved at most the sum of the largest step displacements since the
        # split; only relative rounding, far below NEAR_MARGIN)
        moved += math.sqrt(step2)
        s += 1
    return s, d2, moved
