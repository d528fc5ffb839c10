"""``granflow bench fields``: cost of the continuum fields and their speed/noise trades.

A synthetic trajectory the size of the reference (65 863 beads of 3 mm in a 450 mm drum,
24 mm period, 40 % fill, ~250 000 contacts a frame: the pairs of a random packing closer
than 1.15 d) is written with granflow's TrajectoryWriter (docs/h5md.rst layout, its
default compression). The velocity is the drum's rigid rotation plus Gaussian noise, so
the true velocity gradient is known (L_xz = ω, L_zx = -ω).

Measured (all in one run, so the ratios are meaningful on a loaded machine):

1. seconds per frame: the raw h5py read of the datasets the fields need, vs the read plus
   all moments (numba) plus derive (amortized over the frames), and the end-to-end
   ``granflow.open(...).load()`` when the reader is present;
2. peak traced memory (tracemalloc) while streaming frames into a running pooled sum,
   for few and for all frames: O(one frame + grid), independent of the number of frames;
3. bin size 1.5-5 d: cost per frame and noise (rms error of L / ω, std of φ across
   full bins);
4. window 1-50 frames (pool): cost and noise;
5. regression method: cost, rms error and bias of L in full bins and in bins cut by the
   free surface (correlated positions).

Usage: ``granflow bench fields [--frames 10] [--window-frames 50] [--quick]``.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
import tracemalloc

import numpy as np

R_DRUM = 0.225
PERIOD = 0.024
D = 0.003
RHO = 2500.0
N_BEADS = 65_863
OMEGA = 35 * 2 * math.pi / 60  # rad s-1
NOISE = 0.02  # m s-1, velocity fluctuation
BETA = math.radians(27.0)  # inclination of the free surface


def _bed_level(fill: float) -> float:
    """z of the free surface of a bed filling ``fill`` of the drum's disc."""
    lo, hi = -R_DRUM, R_DRUM
    for _ in range(80):
        h = 0.5 * (lo + hi)
        # area of the disc below z = h
        a = R_DRUM**2 * math.acos(-h / R_DRUM) + h * math.sqrt(R_DRUM**2 - h * h)
        if a / (math.pi * R_DRUM**2) < fill:
            lo = h
        else:
            hi = h
    return 0.5 * (lo + hi)


def synthetic_bed(rng, n=N_BEADS, fill=0.4):
    """Random bead centres in the bed: inside the drum less a radius, below a free surface
    inclined at the dynamic angle of repose BETA, ``z cos β - x sin β < h - d/2``, with h
    set for the fill fraction. Returns the positions and h."""
    h = _bed_level(fill)
    cb, sb = math.cos(BETA), math.sin(BETA)
    pts = []
    got = 0
    while got < n:
        p = np.c_[
            rng.uniform(-R_DRUM, R_DRUM, 2 * n),
            rng.uniform(0, PERIOD, 2 * n),
            rng.uniform(-R_DRUM, R_DRUM, 2 * n),
        ]
        ok = (p[:, 0] ** 2 + p[:, 2] ** 2 < (R_DRUM - D / 2) ** 2) & (
            p[:, 2] * cb - p[:, 0] * sb < h - D / 2
        )
        pts.append(p[ok])
        got += ok.sum()
    return np.concatenate(pts)[:n], h


def rotation_velocity(rng, pos, noise=NOISE):
    v = np.c_[OMEGA * pos[:, 2], np.zeros(len(pos)), -OMEGA * pos[:, 0]]
    return v + noise * rng.normal(size=v.shape)


def contacts(pos, reach=1.15 * D):
    from scipy.spatial import cKDTree

    shifted = pos + np.array([1.0, 0.0, 1.0])
    shifted[:, 1] %= PERIOD
    tree = cKDTree(shifted, boxsize=[4.0, PERIOD, 4.0])
    pairs = tree.query_pairs(reach, output_type="ndarray").astype(np.int32)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]  # the H5MD layout's order
    branch = pos[pairs[:, 0]] - pos[pairs[:, 1]]
    branch[:, 1] -= PERIOD * np.round(branch[:, 1] / PERIOD)
    # repulsive force along the branch, of the order of the hydrostatic load
    depth = np.clip(0.0 - pos[pairs[:, 0], 2], 0, None) + D
    force = (RHO * 9.81 * depth * D * D)[:, None] * branch / np.linalg.norm(branch, axis=1)[:, None]
    return pairs, force, branch


def write_file(path, n_frames, rng, compression=None, n_beads=N_BEADS):
    from granflow.h5md import TrajectoryWriter

    pos, _ = synthetic_bed(rng, n=n_beads)
    n = len(pos)
    pairs, force, branch = contacts(pos)
    mass = np.full(n, RHO * math.pi * D**3 / 6)
    w = TrajectoryWriter(
        path,
        radius=np.full(n, D / 2),
        mass=mass,
        species=np.zeros(n, np.int32),
        scene_json="{}",
        parameters={
            "dt": 1.23e-6,
            "bead_diameter": D,
            "particle_density": RHO,
            "period": PERIOD,
            "drum_radius": R_DRUM,
            "drum_rpm": 35.0,
            "gravity": [0.0, 0.0, -9.81],
        },
        period=PERIOD,
        box_edges=[2 * R_DRUM, PERIOD, 2 * R_DRUM],
        angular_velocity=False,
        overwrite=True,
        **({} if compression is None else {"compression": compression}),
    )
    for t in range(n_frames):
        vel = rotation_velocity(rng, pos)
        w.append(
            t * 10_000,
            t * 0.0123,
            position=pos,
            velocity=vel,
            force=np.zeros((n, 3)),
            pairs=pairs,
            pair_force=force,
            pair_branch=branch,
            wall_bead=np.zeros(0, np.int32),
            wall_id=np.zeros(0, np.int32),
            wall_force=np.zeros((0, 3)),
            wall_branch=np.zeros((0, 3)),
            observables=dict(
                kinetic_energy=0.0,
                contact_count=len(pairs),
                wall_contact_count=0,
                head=float(pos[:, 2].max()),
                shoulder=np.nan,
                centre_of_mass=pos.mean(0),
            ),
        )
    w.close()
    return len(pairs)


def read_frame(f, t, consts):
    """The raw h5py read of everything the fields of frame t need."""
    pos = f["particles/beads/position/value"][t]
    vel = f["particles/beads/velocity/value"][t]
    g = f["contacts/bead_bead"]
    o, c = int(g["offset"][t]), int(g["count"][t])
    pairs = g["pairs"][o : o + c]
    force = g["force"][o : o + c]
    branch = g["branch"][o : o + c]
    if not consts:
        consts["radius"] = f["particles/beads/radius"][()]
        consts["mass"] = f["particles/beads/mass"][()]
    return pos, vel, pairs, force, branch


def _time(fn, repeat=1):
    best = math.inf
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def bench_io(path, n_frames, grid, repeat=3):
    """Seconds per frame of each path, best of ``repeat`` passes run in rotation (so a
    change of machine load hits every path alike)."""
    from concurrent.futures import ThreadPoolExecutor

    import h5py

    from granflow.fields import derive, frame_moments, moments_to_dataset
    from granflow.fields._moments import frame_moments_start

    def stack(moms):
        return derive(
            moments_to_dataset(moms, grid, np.arange(len(moms)) * 1.0, np.arange(len(moms))),
            bead_diameter=D,
            particle_density=RHO,
        )

    with h5py.File(path, "r") as f:
        consts: dict = {}
        p, v, pr, fo, br = read_frame(f, 0, consts)  # warm: metadata, constants, compile
        m0 = frame_moments(grid, p, v, consts["radius"], consts["mass"], pr, fo, br, period=PERIOD)
        stack([m0])

        def raw():
            for t in range(n_frames):
                read_frame(f, t, consts)

        split = {}

        def fields():
            moms, tk = [], 0.0
            for t in range(n_frames):
                p, v, pr, fo, br = read_frame(f, t, consts)
                t1 = time.perf_counter()
                moms.append(
                    frame_moments(
                        grid, p, v, consts["radius"], consts["mass"], pr, fo, br, period=PERIOD
                    )
                )
                tk += time.perf_counter() - t1
            t1 = time.perf_counter()
            split["ds"] = stack(moms)
            td = time.perf_counter() - t1
            split["kern"] = min(split.get("kern", np.inf), tk)
            split["derive"] = min(split.get("derive", np.inf), td)
            split["moms"] = moms

        def piped():  # the read of frame t+1 overlaps the (nogil) kernels of frame t
            moms = []
            with ThreadPoolExecutor(1) as ex:
                nxt = ex.submit(read_frame, f, 0, consts)
                for t in range(n_frames):
                    p, v, pr, fo, br = nxt.result()
                    if t + 1 < n_frames:
                        nxt = ex.submit(read_frame, f, t + 1, consts)
                    moms.append(
                        frame_moments(
                            grid, p, v, consts["radius"], consts["mass"], pr, fo, br, period=PERIOD
                        )
                    )
            stack(moms)

        def overlap():  # the caller reads frame t+1 while the pool threads bin frame t
            moms, pend = [], None
            for t in range(n_frames):
                p, v, pr, fo, br = read_frame(f, t, consts)
                if pend is not None:
                    moms.append(pend.result())
                pend = frame_moments_start(
                    grid, p, v, consts["radius"], consts["mass"], pr, fo, br, period=PERIOD
                )
            moms.append(pend.result())
            split["ds_overlap"] = stack(moms)

        e2e_state = {}

        def e2e():
            import granflow

            ds = granflow.open(path)
            ds.load()
            e2e_state["ds"] = ds

        paths = {"raw": raw, "fields": fields, "piped": piped, "overlap": overlap, "e2e": e2e}
        best = {k: np.inf for k in paths}
        errors = {}
        for _ in range(repeat):
            for k, fn in paths.items():
                if k in errors:
                    continue
                t0 = time.perf_counter()
                try:
                    fn()
                except Exception as err:  # noqa: BLE001 - the reader may not exist in this build
                    errors[k] = err
                    continue
                best[k] = min(best[k], (time.perf_counter() - t0) / n_frames)
        t_one, _ = _time(lambda: stack(split["moms"][:1]), repeat=3)
    r = best["raw"]
    rows = [
        ("raw h5py read (pos, vel, contacts)", r, 1.0),
        ("  moments (numba), per frame", split["kern"] / n_frames, split["kern"] / n_frames / r),
        (
            f"  derive, amortized over {n_frames} frames",
            split["derive"] / n_frames,
            split["derive"] / n_frames / r,
        ),
        ("  derive of a single frame", t_one, t_one / r),
        ("read + moments + derive (all fields)", best["fields"], best["fields"] / r),
        ("  the same, a reader thread reads t+1", best["piped"], best["piped"] / r),
        ("  the same, caller reads t+1, pool bins t", best["overlap"], best["overlap"] / r),
    ]
    if "e2e" in errors:
        err = errors["e2e"]
        rows.append(
            (
                f"granflow.open end to end: unavailable ({type(err).__name__}: {str(err)[:60]})",
                float("nan"),
                float("nan"),
            )
        )
    else:
        rows.append(("granflow.open(path).load() end to end", best["e2e"], best["e2e"] / r))
        same = np.allclose(
            e2e_state["ds"]["pressure"].values,
            split["ds"]["pressure"].values,
            rtol=1e-10,
            equal_nan=True,
        )
        rows.append((f"  (pressure equals the direct path: {same})", float("nan"), float("nan")))
    return rows, split["ds"]


def without_contacts(path, out):
    """A copy of the trajectory without /contacts and without drum_radius (so the grid
    is the beads' extent in frame 0, 55 x 40 bins here): the fields without contacts."""
    import shutil

    import h5py

    shutil.copy(path, out)
    with h5py.File(out, "a") as f:
        del f["contacts"]
        del f["parameters"].attrs["drum_radius"]
    return out


def read_raw(path, n_frames):
    """The raw h5py read of what the fields need, every frame: positions, velocities and,
    when stored, the contact pairs, forces and branches (the issue-13 baseline)."""
    import h5py

    with h5py.File(path, "r") as f:
        for t in range(n_frames):
            f["particles/beads/position/value"][t]
            f["particles/beads/velocity/value"][t]
            if "contacts" in f:
                g = f["contacts/bead_bead"]
                o, c = int(g["offset"][t]), int(g["count"][t])
                g["pairs"][o : o + c]
                g["force"][o : o + c]
                g["branch"][o : o + c]


def open_and_load(path):
    """``granflow.open(path).load()``: the open and every variable of every frame."""
    import granflow

    ds = granflow.open(path)
    ds.load()
    ds.close()


def bench_open(path, n_frames, repeat=5):
    """Seconds per frame of the raw h5py read of what the fields need (positions,
    velocities and, when stored, the contact pairs, forces and branches) and of
    ``granflow.open(path).load()`` (every variable of every frame, the open included),
    best of ``repeat`` passes alternating the two."""

    def raw():
        read_raw(path, n_frames)

    def e2e():
        open_and_load(path)

    e2e()  # compile, page cache
    best = {"raw": np.inf, "e2e": np.inf}
    for _ in range(repeat):
        for k, fn in (("raw", raw), ("e2e", e2e)):
            t0 = time.perf_counter()
            fn()
            best[k] = min(best[k], (time.perf_counter() - t0) / n_frames)
    return best["raw"], best["e2e"]


def bench_memory(path, grid, frames_list):
    import h5py

    from granflow.fields import frame_moments

    out = []
    with h5py.File(path, "r") as f:
        consts: dict = {}
        for n in frames_list:
            tracemalloc.start()
            acc = None
            for t in range(n):
                p, v, pr, fo, br = read_frame(
                    f, t % f["particles/beads/position/value"].shape[0], consts
                )
                m = frame_moments(
                    grid, p, v, consts["radius"], consts["mass"], pr, fo, br, period=PERIOD
                )
                acc = m if acc is None else {k: acc[k] + m[k] for k in acc}
                del p, v, pr, fo, br, m
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()
            out.append((n, peak / 2**20))
        p, v, pr, fo, br = read_frame(f, 0, consts)
        frame_mb = sum(a.nbytes for a in (p, v, pr, fo, br)) / 2**20
        grid_mb = sum(a.nbytes for a in acc.values()) / 2**20
    return out, frame_mb, grid_mb


def bench_memory_open(path, frames_list):
    """Peak traced memory of the end-to-end lazy path: pool all frames of the file in
    one window through dask chunks of one frame (the reader's streaming route)."""
    out = []
    for n in frames_list:
        try:
            import dask

            import granflow
            from granflow.fields import pool

            tracemalloc.start()
            ds = granflow.open(path, chunks={"time": 1}).isel(time=slice(0, n))
            with dask.config.set(scheduler="synchronous"):
                _ = pool(ds, time=n)["pressure"].values  # computes the pooled window
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()
            out.append((n, peak / 2**20))
        except Exception:  # noqa: BLE001 - a size that fails is a NaN row of the table
            tracemalloc.stop()
            out.append((n, float("nan")))
    return out


def _l_error(ds, mask):
    """rms |L - L_true|_F / ω over the bins in mask, and mean divergence / ω."""
    L = ds.velocity_gradient.values
    true = np.zeros((3, 3))
    true[0, 2], true[2, 0] = OMEGA, -OMEGA
    err = np.sqrt(((L - true) ** 2).sum((-1, -2))) / OMEGA
    sel = np.broadcast_to(mask, err.shape) & np.isfinite(err)
    div = ds.divergence.values / OMEGA
    if not sel.any():
        return float("nan"), float("nan"), 0
    return (
        float(np.sqrt(np.mean(err[sel] ** 2))),
        float(np.median(err[sel])),
        float(np.sqrt(np.mean(div[sel] ** 2))),
        int(sel.sum()),
    )


def _classes(grid, h, bin_size):
    """full bins (entirely in the bed) and surface bins (cut by the inclined free surface,
    so that the positions in them are correlated)."""
    X, Z = np.meshgrid(grid.x_edges, grid.z_edges, indexing="ij")
    f = Z * math.cos(BETA) - X * math.sin(BETA) - (h - D / 2)  # < 0 below the surface
    corners = np.stack([f[:-1, :-1], f[1:, :-1], f[:-1, 1:], f[1:, 1:]])
    full = grid.inside & (corners.max(0) < 0)
    surf = grid.inside & (corners.min(0) < 0) & (corners.max(0) > 0)
    return full, surf


def bench_bins(rng, sizes, pos, zs, pairs, force, branch):
    from granflow.fields import Grid, derive, frame_moments, moments_to_dataset

    rows = []
    vel = rotation_velocity(rng, pos)
    n = len(pos)
    rad, mass = np.full(n, D / 2), np.full(n, RHO * math.pi * D**3 / 6)
    for b in sizes:
        grid = Grid.for_drum(R_DRUM, PERIOD, b * D)
        frame_moments(grid, pos[:10], vel[:10], rad[:10], mass[:10])  # compiled already; warm
        tm, m = _time(
            lambda: frame_moments(grid, pos, vel, rad, mass, pairs, force, branch, period=PERIOD), 2
        )
        td, ds = _time(
            lambda: derive(
                moments_to_dataset([m], grid, [0.0], [0]), bead_diameter=D, particle_density=RHO
            ),
            2,
        )
        full, _ = _classes(grid, zs, b)
        e, _, _, nb = _l_error(ds, full)
        phi = ds.packing_fraction.values[0][full]
        cnt = ds["bead_count"].values[0][full]
        rows.append(
            (b, grid.nx * grid.nz, tm, td, float(cnt.mean()), e, float(phi.std() / phi.mean()), nb)
        )
    return rows


def window_stack(rng, grid, n_frames, n=N_BEADS, noise=NOISE):
    from granflow.fields import frame_moments, moments_to_dataset

    moms = []
    zs = None
    rad, mass = np.full(n, D / 2), np.full(n, RHO * math.pi * D**3 / 6)
    for _ in range(n_frames):  # fresh positions and noise: independent snapshots
        pos, zs = synthetic_bed(rng, n)
        moms.append(
            frame_moments(grid, pos, rotation_velocity(rng, pos, noise), rad, mass, period=PERIOD)
        )
    return moments_to_dataset(moms, grid, np.arange(n_frames) * 1.0, np.arange(n_frames)), zs


def bench_windows(ds, grid, zs, windows):
    from granflow.fields import pool

    rows = []
    full, _ = _classes(grid, zs, None)
    pool(ds.isel(time=slice(0, 2)), time=1, bead_diameter=D, particle_density=RHO)  # warm
    for w in windows:
        if w > ds.sizes["time"]:
            continue
        tp, pooled = _time(lambda: pool(ds, time=w, bead_diameter=D, particle_density=RHO))
        e, _, _, nb = _l_error(pooled, full)
        rows.append((w, pooled.sizes["time"], tp, tp / ds.sizes["time"], e))
    return rows


def bench_methods(ds, clean, grid, zs):
    """cost, rms error with noise, and the bias on noise-free snapshots (``clean``)."""
    from granflow.fields import derive

    rows = []
    full, surf = _classes(grid, zs, None)
    for method in ("full", "componentwise"):
        t, out = _time(lambda: derive(ds, method=method, bead_diameter=D, particle_density=RHO), 2)
        ef, _, _, nf = _l_error(out, full)
        es, esm, _, ns = _l_error(out, surf)
        c = derive(clean, method=method, bead_diameter=D, particle_density=RHO)
        bf, _, _, _ = _l_error(c, full)
        bs, _, divs, _ = _l_error(c, surf)
        rows.append((method, t / ds.sizes["time"], ef, es, esm, bf, bs, divs, nf, ns))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="granflow bench fields", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--frames", type=int, default=10, help="frames of the synthetic file (default 10)"
    )
    ap.add_argument(
        "--window-frames", type=int, default=50, help="in-memory snapshots for the window trade"
    )
    ap.add_argument("--quick", action="store_true", help="a small, fast run (CI smoke test)")
    ap.add_argument("--keep", default=None, help="write the synthetic file here and keep it")
    ap.add_argument(
        "--compression",
        default=None,
        choices=["gzip", "lzf", "none"],
        help="the writer's compression (default: the writer's default, gzip)",
    )
    args = ap.parse_args(argv)
    if args.quick:
        args.frames, args.window_frames = 3, 6
    import numba

    from granflow.fields import Grid

    rng = np.random.default_rng(2026)
    print(
        f"granflow bench fields: {N_BEADS} beads, numba threads {numba.config.NUMBA_NUM_THREADS}, "
        f"cpus {os.cpu_count()}",
        flush=True,
    )
    tmp = tempfile.TemporaryDirectory()
    path = args.keep or os.path.join(tmp.name, "bench_fields.h5")
    t0 = time.perf_counter()
    m = write_file(path, args.frames, rng, compression=args.compression)
    print(
        f"wrote {path}: {args.frames} frames, {m} contacts a frame, "
        f"{os.path.getsize(path) / 2**20:.0f} MB in {time.perf_counter() - t0:.1f} s",
        flush=True,
    )
    grid = Grid.for_drum(R_DRUM, PERIOD, 2.5 * D)

    rows, _ = bench_io(path, args.frames, grid)
    print(
        f"\n1. cost per frame, grid {grid.nx} x {grid.nz} (2.5 d bins), best of 3 passes in rotation"
    )
    print(f"{'path':<52} {'s/frame':>9} {'x raw':>7}")
    for name, s, r in rows:
        print(f"{name:<52} {s:9.4f} {r:7.2f}" if np.isfinite(s) else name)

    bare = without_contacts(path, os.path.join(tmp.name, "bench_fields_no_contacts.h5"))
    print("\n1b. granflow.open(path).load() against the raw read, best of 5 alternating passes")
    for label, p in (("with contacts", path), ("without contacts (55 x 40 bins)", bare)):
        r, e = bench_open(p, args.frames)
        print(f"   {label:<34} raw {r:8.4f} s/frame  all fields {e:8.4f} s/frame  {e / r:5.2f}x")

    few, every = 2, max(args.frames * 3, 6)
    mem, frame_mb, grid_mb = bench_memory(path, grid, [few, every])
    print(
        f"\n2. peak traced memory streaming into a running pooled sum "
        f"(one frame's raw data {frame_mb:.1f} MB, one frame's moments {grid_mb:.1f} MB)"
    )
    for n, mb in mem:
        print(f"   {n:4d} frames: peak {mb:7.1f} MB")
    for n, mb in bench_memory_open(path, [max(2, args.frames // 2), args.frames]):
        print(
            f"   granflow.open(path, chunks={{'time': 1}}) -> pool(time=n).pressure, n = {n:3d}: "
            f"peak {mb:7.1f} MB"
            if np.isfinite(mb)
            else "   granflow.open: unavailable"
        )

    pos, zs = synthetic_bed(rng)
    pairs, force, branch = contacts(pos)
    print("\n3. bin size (one frame, 65 863 beads): cost and noise")
    print(
        f"{'bin/d':>6} {'bins':>6} {'moments s':>10} {'derive s':>9} {'N/bin':>7} {'rms|dL|/w':>10} {'std phi/phi':>12}"
    )
    for b, nb, tm, td, cnt, e, sphi, _ in bench_bins(
        rng, [1.5, 2.5, 3.5, 5.0], pos, zs, pairs, force, branch
    ):
        print(f"{b:6.1f} {nb:6d} {tm:10.4f} {td:9.4f} {cnt:7.1f} {e:10.3f} {sphi:12.4f}")

    ds, zs = window_stack(rng, grid, args.window_frames)
    print(f"\n4. window (pool over {args.window_frames} independent snapshots, 2.5 d bins)")
    print(f"{'window':>6} {'windows':>8} {'pool s':>8} {'s/frame':>8} {'rms|dL|/w':>10}")
    for w, nw, tp, tpf, e in bench_windows(ds, grid, zs, [1, 2, 5, 10, 25, 50]):
        print(f"{w:6d} {nw:8d} {tp:8.3f} {tpf:8.4f} {e:10.3f}")

    clean, _ = window_stack(rng, grid, max(2, args.window_frames // 10), noise=0.0)
    print("\n5. regression method (per-frame fields, 2.5 d bins; rms |L - L_true|_F / ω)")
    print(
        f"{'method':<14} {'s/frame':>8} {'noisy full':>11} {'noisy surf (median)':>20} "
        f"{'bias full':>10} {'bias surf':>10} {'rms div/w surf':>15}"
    )
    rows = bench_methods(ds, clean, grid, zs)
    for method, tpf, ef, es, esm, bf, bs, divs, _, _ in rows:
        print(
            f"{method:<14} {tpf:8.4f} {ef:11.3f} {es:11.3f} ({esm:6.3f}) {bf:10.2e} {bs:10.2e} {divs:15.2e}"
        )
    nf, ns = rows[-1][-2:]  # the same sample counts for every method
    print(
        f"   ({nf} full-bin and {ns} surface-bin samples with noise {NOISE} m/s; bias: noise-free "
        f"snapshots; ω = {OMEGA:.3f} rad/s)"
    )
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
