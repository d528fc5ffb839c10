"""Cell lists and the Verlet (skin) half neighbour list, with tangential history transfer.

The list holds every pair (i, j), i < j, whose surfaces are closer than ``skin``, in CSR
form: the neighbours of bead i are ``nbr[start[i]:start[i+1]]`` (sorted). It stays valid
until some bead has moved more than ``skin / 2`` since it was built. On a rebuild the
tangential spring of each pair is copied from the old list (a search in bead i's old
row), so history survives rebuilds for the life of the contact.

``transpose`` gives the entries in which each bead is the second bead (a per-bead view
of the list, for analysis; the kernels use fixed chunks with spill buffers instead).

Cells: cubic-ish boxes of edge >= cutoff over the beads' bounding box in x and z, and
over the periodic length in y (wrapped). Their number is capped at ~8 per bead, so that a
scattered scene cannot allocate a huge grid (cells then grow; the list is unchanged).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from . import _threads

_MAX_CELLS = 1 << 22


@njit(cache=True)
def _grid(x, cutoff, period):
    """Cell grid geometry: origin (3,), cell size (3,), dims (3,)."""
    n = x.shape[0]
    lo = np.empty(3)
    hi = np.empty(3)
    for a in range(3):
        lo[a] = x[0, a]
        hi[a] = x[0, a]
    for i in range(1, n):
        for a in range(3):
            v = x[i, a]
            if v < lo[a]:
                lo[a] = v
            if v > hi[a]:
                hi[a] = v
    size = np.empty(3)
    dims = np.empty(3, np.int64)
    for a in range(3):
        if a == 1 and period > 0.0:
            lo[a] = 0.0
            d = int(period // cutoff)
            if d < 1:
                d = 1
            dims[a] = d
            size[a] = period / d
        else:
            ext = hi[a] - lo[a]
            d = int(ext // cutoff) + 1
            if d < 1:
                d = 1
            dims[a] = d
            size[a] = max(cutoff, ext / d * 1.000001 + 1e-300)
    # cap the total number of cells at ~8 per bead (scattered scenes: beads far apart would
    # otherwise make a huge, nearly empty grid at every rebuild)
    cap = min(_MAX_CELLS, max(4096, 8 * n))
    while dims[0] * dims[1] * dims[2] > cap:
        for a in range(3):
            if a == 1 and period > 0.0:
                if dims[a] > 1:
                    dims[a] = max(1, dims[a] // 2)
                    size[a] = period / dims[a]
            elif dims[a] > 1:
                dims[a] = (dims[a] + 1) // 2
                size[a] = size[a] * 2.0
    return lo, size, dims


@njit(cache=True)
def _cell_of(xi, yi, zi, lo, size, dims, period):
    cx = int((xi - lo[0]) / size[0])
    if period > 0.0:
        yw = yi - period * np.floor(yi / period)
        cy = int(yw / size[1])
    else:
        cy = int((yi - lo[1]) / size[1])
    cz = int((zi - lo[2]) / size[2])
    cx = min(max(cx, 0), dims[0] - 1)
    cy = min(max(cy, 0), dims[1] - 1)
    cz = min(max(cz, 0), dims[2] - 1)
    return cx, cy, cz


@njit(cache=True)
def build_cells(x, cutoff, period):
    """Counting sort of beads into cells. Returns (lo, size, dims, cell_start, cell_beads)."""
    lo, size, dims = _grid(x, cutoff, period)
    n = x.shape[0]
    ncell = dims[0] * dims[1] * dims[2]
    cell = np.empty(n, np.int64)
    counts = np.zeros(ncell + 1, np.int64)
    for i in range(n):
        cx, cy, cz = _cell_of(x[i, 0], x[i, 1], x[i, 2], lo, size, dims, period)
        c = (cx * dims[1] + cy) * dims[2] + cz
        cell[i] = c
        counts[c + 1] += 1
    for c in range(ncell):
        counts[c + 1] += counts[c]
    fill = counts[:-1].copy()
    beads = np.empty(n, np.uint32)
    for i in range(n):  # ascending i within each cell
        c = cell[i]
        beads[fill[c]] = i
        fill[c] += 1
    return lo, size, dims, counts, beads


@njit(cache=True)
def _y_offsets(ny, period):
    """Cell offsets along y: with a period and fewer than 3 cells, -1 and +1 (or 0) are
    the same cell, to be visited once."""
    if ny >= 3 or period <= 0.0:
        return np.array([-1, 0, 1])
    if ny == 2:
        return np.array([0, 1])
    return np.array([0])


@njit(parallel=True, cache=True)
def _scan(x, rad, skin, period, lo, size, dims, cstart, cbeads, counts, rows):
    """For each bead i, the neighbours j > i with gap < skin, in ``rows[i, :counts[i+1]]``.

    ``counts[i+1]`` is the number found even when it exceeds the capacity of ``rows``
    (then only the first ones are kept: the caller scans again with more room).
    """
    n = x.shape[0]
    cap = rows.shape[1]
    yoff = _y_offsets(dims[1], period)
    half = 0.5 * period
    for i in prange(n):
        xi = x[i, 0]
        yi = x[i, 1]
        zi = x[i, 2]
        ri = rad[i]
        cx, cy, cz = _cell_of(xi, yi, zi, lo, size, dims, period)
        k = 0
        for ox in range(-1, 2):
            ax = cx + ox
            if ax < 0 or ax >= dims[0]:
                continue
            for oy in yoff:
                ay = cy + oy
                if period > 0.0:
                    ay = ay % dims[1]
                elif ay < 0 or ay >= dims[1]:
                    continue
                # the cells cz-1 .. cz+1 of a column are consecutive: one run of beads
                col = (ax * dims[1] + ay) * dims[2]
                c0 = col + max(cz - 1, 0)
                c1 = col + min(cz + 1, dims[2] - 1)
                # (unsigned indices: no negative-index wraparound code on each access)
                for q in range(np.uint64(cstart[c0]), np.uint64(cstart[c1 + 1])):
                    j = cbeads[q]
                    dx = x[j, 0] - xi
                    dy = x[j, 1] - yi
                    dz = x[j, 2] - zi
                    if period > 0.0:  # (y is wrapped into [0, period) at a rebuild)
                        if dy > half:
                            dy -= period
                        elif dy < -half:
                            dy += period
                    cut = ri + rad[j] + skin
                    # branch-free test (j > i is a coin toss for the branch predictor)
                    near = (dx * dx + dy * dy + dz * dz < cut * cut) & (j > i)
                    if near:
                        if k < cap:
                            rows[i, k] = j
                        k += 1
        counts[i + 1] = k


@njit(parallel=True, cache=True)
def _compact(rows, start, nbr):
    """Rows into CSR, each sorted (a canonical order independent of the cell grid)."""
    n = rows.shape[0]
    for i in prange(n):
        base = start[i]
        k = start[i + 1] - base
        for a in range(k):
            v = rows[i, a]
            b = base + a - 1
            while b >= base and nbr[b] > v:  # insertion sort: rows hold a few entries
                nbr[b + 1] = nbr[b]
                b -= 1
            nbr[b + 1] = v


def build_list(x, rad, skin, period):
    """Half neighbour list (CSR) of pairs with surface gap < skin (see :func:`_build_list`).

    numba's threading is set up first (``_threads.configure``; the scan is the first
    parallel kernel that a scene's validation or an engine runs).
    """
    _threads.configure()
    return _build_list(x, rad, skin, period)


@njit(cache=True)
def _build_list(x, rad, skin, period):
    """Half neighbour list (CSR) of pairs with surface gap < skin.

    One scan of the cells into rows of fixed capacity (16; again with the largest row
    found if a row is longer: polydisperse beds), then the rows compacted and sorted.

    Returns
    -------
    start : (N+1,) int64
    nbr : (M,) int64, sorted within each row, nbr > row index
    """
    cutoff = 2.0 * rad.max() + skin
    lo, size, dims, cstart, cbeads = build_cells(x, cutoff, period)
    return list_from_cells(x, rad, skin, period, lo, size, dims, cstart, cbeads)


def cell_sort(x, rad, skin, period):
    """The beads' cell order for the list's cells (see :func:`sorted_list`): ``perm``
    (the old index of each new bead) and the cells, for :func:`sorted_list`."""
    _threads.configure()
    cutoff = 2.0 * rad.max() + skin
    lo, size, dims, cstart, cbeads = build_cells(x, cutoff, period)
    return cbeads.astype(np.int64), (lo, size, dims, cstart)


def sorted_list(x, rad, skin, period, cells):
    """The list of beads already in the cell order of ``cells`` (:func:`cell_sort` of the
    same beads before the permutation: the grid depends on the beads' extent only, and in
    cell order the beads of each cell are consecutive, ascending), without counting the
    cells again: the same list as :func:`build_list` of ``x``."""
    lo, size, dims, cstart = cells
    ident = np.arange(x.shape[0], dtype=np.uint32)
    return list_from_cells(x, rad, skin, period, lo, size, dims, cstart, ident)


@njit(cache=True)
def list_from_cells(x, rad, skin, period, lo, size, dims, cstart, cbeads):
    """The list (see :func:`_build_list`) from the beads' cells (:func:`build_cells`)."""
    n = x.shape[0]
    counts = np.zeros(n + 1, np.int64)
    rows = np.empty((n, 16), np.uint32)
    _scan(x, rad, skin, period, lo, size, dims, cstart, cbeads, counts, rows)
    longest = counts.max()
    if longest > rows.shape[1]:
        rows = np.empty((n, longest), np.uint32)
        _scan(x, rad, skin, period, lo, size, dims, cstart, cbeads, counts, rows)
    for i in range(n):
        counts[i + 1] += counts[i]
    nbr = np.empty(counts[n], np.int64)
    _compact(rows, counts, nbr)
    return counts, nbr


@njit(cache=True)
def transpose(start, nbr, n):
    """Entries by second bead: bead j is the second bead of ``nbr[tidx[tstart[j]:tstart[j+1]]]``."""
    m = nbr.shape[0]
    tstart = np.zeros(n + 1, np.int64)
    for k in range(m):
        tstart[nbr[k] + 1] += 1
    for j in range(n):
        tstart[j + 1] += tstart[j]
    fill = tstart[:-1].copy()
    tidx = np.empty(m, np.int64)
    for i in range(n):  # ascending first bead: fixed order
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            tidx[fill[j]] = k
            fill[j] += 1
    return tstart, tidx


@njit(parallel=True, cache=True)
def carry_history(old_start, old_nbr, old_hist, old_touch, start, nbr, hist, touch):
    """Copy the tangential spring and contact flag of pairs present in both lists."""
    n = start.shape[0] - 1
    for i in prange(n):
        a0 = old_start[i]
        a1 = old_start[i + 1]
        a = a0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            # both rows are sorted: merge walk
            while a < a1 and old_nbr[a] < j:
                a += 1
            if a < a1 and old_nbr[a] == j:
                touch[k] = old_touch[a]
                for c in range(hist.shape[1]):
                    hist[k, c] = old_hist[a, c]
            else:
                touch[k] = 0
                for c in range(hist.shape[1]):
                    hist[k, c] = 0.0
