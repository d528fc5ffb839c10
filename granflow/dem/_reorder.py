"""Re-sorting the beads by neighbour-list cell at a rebuild (``Engine(resort=True)``).

Beads close in space are kept close in memory: the pair kernels gather the data of both
beads of each list entry, and beyond the L2 cache a mixed order costs up to 3x
(docs/benchmarks/dem.rst, *Scale*). At a rebuild the cells are counted (the same cells
as the list's scan), every per-bead array is gathered into cell order, and the
neighbour list built in the new order; the springs and contact flags of the old list are
carried to the new entries through the permutation (:func:`carry_history_permuted`).

``perm[k]`` is the old index of the bead that becomes bead ``k``. In cell order (a
counting sort, ascending old index within a cell) the beads of each cell are consecutive
and the cells' beads are in ascending new index, so the list's scan of the new order
can take the cell starts as they are and the beads as ``arange(n)``.

Everything here is a gather (no sums): the results do not depend on the thread count.
"""

from __future__ import annotations

from numba import njit, prange


@njit(parallel=True, cache=True)
def gather_beads(perm, src, dst):
    """The per-bead arrays of :class:`~granflow.dem._state.Beads` ``src`` in the order
    ``perm``, into those of ``dst`` (of the same shapes; ``w``, ``wp``, ``tq`` may have no
    rows: a frictionless scene). ``x_ref`` is not gathered but set to the new ``x`` (a
    rebuild's reference positions)."""
    x, v, w, vp, wp, f, tq = src.x, src.v, src.w, src.vp, src.wp, src.f, src.tq
    rad, mass, inv_m, inv_i = src.rad, src.mass, src.inv_m, src.inv_i
    x2, v2, w2, vp2, wp2, f2, tq2 = dst.x, dst.v, dst.w, dst.vp, dst.wp, dst.f, dst.tq
    xr2, rad2, mass2, im2, ii2 = dst.x_ref, dst.rad, dst.mass, dst.inv_m, dst.inv_i
    n = perm.shape[0]
    rot = w.shape[0] == n
    for k in prange(n):
        i = perm[k]
        # (the 1-D stores first: placed after the `if rot` block below, with the arrays
        # taken from the NamedTuple arguments, numba 0.68.1's parfor lowering dropped
        # them, leaving the arrays unwritten; with flat array arguments it did not)
        rad2[k] = rad[i]
        mass2[k] = mass[i]
        im2[k] = inv_m[i]
        ii2[k] = inv_i[i]
        for a in range(3):
            xa = x[i, a]
            x2[k, a] = xa
            xr2[k, a] = xa
            v2[k, a] = v[i, a]
            vp2[k, a] = vp[i, a]
            f2[k, a] = f[i, a]
        if rot:
            for c in range(3):
                w2[k, c] = w[i, c]
                wp2[k, c] = wp[i, c]
                tq2[k, c] = tq[i, c]


@njit(parallel=True, cache=True)
def gather_rows(a, perm, per, out):
    """Rows ``per * i + s`` of ``a`` (``per`` slots per bead: the flat walls' contacts;
    1 for the drum's) in the bead order ``perm``, into ``out`` (of ``a``'s shape); an
    array without rows stays empty."""
    if a.shape[0] == 0:
        return
    n = perm.shape[0]
    for k in prange(n):
        src = perm[k] * per
        dst = k * per
        for s in range(per):
            for c in range(a.shape[1]):
                out[dst + s, c] = a[src + s, c]


def gather_flags(a, perm, per, out):
    """:func:`gather_rows` for a 1-D array (contact flags), as one-column views."""
    gather_rows(a.reshape(-1, 1), perm, per, out.reshape(-1, 1))


@njit(parallel=True, cache=True)
def carry_history_permuted(old_start, old_nbr, old_hist, old_touch, perm, start, nbr, hist, touch):
    """The spring and flag of each entry of the new list (new bead indices) from the old
    list (old indices), for the pairs present in both; zero for new pairs.

    New entry (a, b), a < b, is the old pair (perm[a], perm[b]), held by the old list in
    the row of the smaller old index. The spring of an entry is that of its first bead
    (``-integral of v_t dt``, v_t the contact-point velocity of the second relative to the
    first): when the two beads swap roles it changes sign.
    """
    n = start.shape[0] - 1
    nc = hist.shape[1]
    for a in prange(n):
        pa = perm[a]
        for k in range(start[a], start[a + 1]):
            pb = perm[nbr[k]]
            i = pa
            j = pb
            sign = 1.0
            if pb < pa:
                i = pb
                j = pa
                sign = -1.0
            found = -1
            for q in range(old_start[i], old_start[i + 1]):  # sorted: stop at j or beyond
                o = old_nbr[q]
                if o >= j:
                    if o == j:
                        found = q
                    break
            if found >= 0:
                touch[k] = old_touch[found]
                for c in range(nc):
                    hist[k, c] = sign * old_hist[found, c]
            else:
                touch[k] = 0
                for c in range(nc):
                    hist[k, c] = 0.0


@njit(cache=True)
def is_identity(perm):
    """Whether ``perm`` is ``arange(n)``."""
    for k in range(perm.shape[0]):
        if perm[k] != k:
            return False
    return True
