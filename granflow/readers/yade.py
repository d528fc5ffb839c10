"""Convert YADE runs into granflow's H5MD layout, with their contacts.

YADE has no standard trajectory format, and its Python (Debian's system ``python3``, with
its own numpy, no h5py) cannot import granflow. The route is therefore the LAMMPS one: a
tiny exporter runs inside YADE and writes each frame as a ``.npz`` of plain arrays
(:mod:`granflow.readers.yade_export`, numpy only; ``python -m granflow.readers.yade
--exporter`` prints its path to copy beside the YADE script), and :func:`convert`, in
granflow's environment, turns the folder into a granflow file (``granflow convert yade
FRAMES/ -o run.h5``)::

    from granflow.readers import yade
    yade.convert("frames/", "run.h5", drum_radius=0.03)
    ds = granflow.open("run.h5")

What is converted: the spheres (ids sorted, the order of the first frame), their radii,
masses, positions, velocities, angular velocities and ``O.forces.f`` (contact forces only:
``NewtonIntegrator`` adds gravity as an acceleration, so nothing is subtracted), and every
real interaction of a sphere: sphere-sphere as a pair record, sphere-other body (facets,
walls, boxes) as a wall record. YADE's ``Law2_ScGeom_*`` laws apply ``-(normalForce +
shearForce)`` to ``id1``: the pair force on the lower index is that, flipped when the
lower index is ``id2``; branch vectors are ``x_alpha - x_beta`` (minimum image in a
periodic cell) and, for walls, ``x_bead - contactPoint``. Walls listed as the exporter's
``drum`` get ``wall = -1``, the others ``k = 0, 1, ...`` in the order of their body ids.

**Force balance.** With the exporter between ``InteractionLoop`` and ``NewtonIntegrator``
(its documented place), records and ``O.forces.f`` are one evaluation of one state, so
each frame balances to round-off: on the test drum (300 beads, YADE 2023.02a, 127-170
pairs and 34-47 wall contacts a frame) the largest per-bead residual is 1.7e-18 to
3.5e-18 N, 4.5e-16 to 8.9e-16 of the median contact force (3.5e-3 to 4.8e-3 N), in each of
the three frames; leaving out the shear force gives O(1). The residual is stored per frame as the
observables ``force_balance_residual`` [N] and ``force_balance_relative``, summarised in
``/parameters`` ``import_notes``, with a
:class:`~granflow.readers.lammps.ForceBalanceWarning` above ``balance_tolerance``.
"""

from __future__ import annotations

import glob
import json
import math
import os
import tempfile
import warnings
import zipfile

import numpy as np

from granflow.errors import MissingDataError

from ._dump import DumpError
from .lammps import _PERMUTATION, ForceBalanceWarning

__all__ = ["EXPORTER", "YadeError", "convert"]

#: the exporter to run inside YADE (a standalone file: numpy only)
EXPORTER = os.path.join(os.path.dirname(os.path.abspath(__file__)), "yade_export.py")
_FORMAT = "granflow-yade-frames 1"
_FRAME_KEYS = (
    "step",
    "time",
    "dt",
    "ids",
    "radius",
    "mass",
    "position",
    "velocity",
    "angular_velocity",
    "force",
    "id1",
    "id2",
    "normal_force",
    "shear_force",
    "contact_point",
)


class YadeError(DumpError):
    """A folder of YADE frames is malformed or inconsistent."""


def _frames(folder: str) -> tuple[dict, list[str]]:
    meta_path = os.path.join(folder, "meta.json")
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"{folder}: no such folder of YADE frames")
    if not os.path.isfile(meta_path):
        raise MissingDataError(
            f"{folder}: no meta.json; this is not a folder written by granflow's YADE "
            f"exporter. Fix: run the YADE script with GranflowExporter ({EXPORTER})"
        )
    with open(meta_path) as f:
        meta = json.load(f)
    if meta.get("format") != _FORMAT:
        raise YadeError(
            f"{meta_path}: format {meta.get('format')!r}, expected {_FORMAT!r}; "
            "export again with this granflow's yade_export.py"
        )
    paths = sorted(glob.glob(os.path.join(folder, "frame_*.npz")))
    if not paths:
        raise YadeError(
            f"{folder}: meta.json but no frame_*.npz; the YADE run exported no "
            "frame (is the PyRunner dead, or its iterPeriod longer than the run?)"
        )
    return meta, paths


def _load(path: str) -> dict | None:
    """The arrays of one frame, or None when the file was cut off (a killed run)."""
    with open(path, "rb") as fh:
        try:
            z = np.load(fh)
            data = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile):
            return None
    missing = [k for k in _FRAME_KEYS if k not in data]
    if missing:
        raise MissingDataError(
            f"{path}: no {', '.join(missing)} in the frame file; "
            "export again with granflow's yade_export.py"
        )
    return data


def convert(
    frames: str | os.PathLike,
    output: str | os.PathLike,
    *,
    drum_radius: float | None = None,
    drum_axis: str = "y",
    overwrite: bool = False,
    balance_tolerance: float = 1e-6,
    progress: bool | None = None,
) -> str:
    """Convert a folder of YADE frames (:mod:`granflow.readers.yade_export`) to H5MD.

    Parameters
    ----------
    frames : str or path-like
        The exporter's folder: ``meta.json`` and ``frame_<step>.npz`` files.
    output : str or path-like
        The H5MD file to write.
    drum_radius : float, optional
        Radius of the drum about ``drum_axis`` through the origin [m]; stored in
        ``/parameters`` (the bin grid then covers the drum).
    drum_axis : {"x", "y", "z"}
        The drum's axis; vectors are cyclically permuted to put it on granflow's y.
    overwrite : bool
        Replace ``output`` if it exists.
    balance_tolerance : float
        Largest per-bead force-balance residual over the median contact force before a
        :class:`~granflow.readers.lammps.ForceBalanceWarning` (default 1e-6: YADE's
        records balance to round-off when exported at the documented place).
    progress : bool, optional
        Show a progress bar (default: when stderr is a terminal).

    Returns
    -------
    str
        The path written.

    Raises
    ------
    YadeError
        (a :class:`~granflow.errors.TrajectoryError`) Frames whose spheres differ from the
        first frame's, steps that do not increase, a folder without frames.
    MissingDataError
        No ``meta.json`` (not the exporter's folder) or a frame lacking arrays.

    Examples
    --------
    >>> from granflow.readers import yade
    >>> yade.convert("frames/", "run.h5", drum_radius=0.03)      # doctest: +SKIP
    'run.h5'
    """
    from tqdm.auto import tqdm

    from granflow.h5md import TrajectoryWriter

    folder, output = os.fspath(frames), os.fspath(output)
    if drum_axis not in _PERMUTATION:
        raise ValueError(f"drum_axis={drum_axis!r}; expected 'x', 'y' or 'z'")
    perm = list(_PERMUTATION[drum_axis])
    R = None
    if drum_radius is not None:
        R = float(drum_radius)
        if not (math.isfinite(R) and R > 0):
            raise ValueError(f"drum_radius={drum_radius!r}; expected a positive length in m")
    if os.path.exists(output) and not overwrite:
        raise FileExistsError(
            f"{output}: file already exists; pass overwrite=True "
            "(--overwrite) to replace it, or choose another output path"
        )
    meta, paths = _frames(folder)
    drum = {int(i) for i in meta.get("drum", meta.get("walls", []))}
    others = sorted({int(i) for i in meta.get("walls", [])} - drum)
    wall_index = {w: k for k, w in enumerate(others)}
    cell = meta.get("periodic_cell")
    box_len = None if cell is None else np.array([cell[k][k] for k in range(3)])[perm]
    if cell is not None and np.any(np.abs(np.array(cell) - np.diag(np.diag(cell))) > 0):
        raise YadeError(
            f"{folder}: the periodic cell is sheared ({cell}); only orthogonal cells are converted"
        )
    gravity = np.asarray(meta.get("gravity", [0, 0, 0]), np.float64)[perm]

    directory = os.path.dirname(os.path.abspath(output))
    fd, tmp = tempfile.mkstemp(
        prefix=f".{os.path.basename(output)}.", suffix=".partial", dir=directory
    )
    os.close(fd)
    notes, residuals = [], []
    writer = None
    bar = tqdm(
        paths,
        disable=None if progress is None else not progress,
        leave=False,
        desc=os.path.basename(folder.rstrip("/")),
        unit="frame",
    )
    try:
        last = None
        for k, path in enumerate(bar):
            fr = _load(path)
            if fr is None:
                if k == len(paths) - 1:
                    notes.append(
                        f"{path}: cut off (a killed run); dropped, the frames before it kept."
                    )
                    break
                raise YadeError(
                    f"{path}: unreadable (damaged), and frames follow it; export "
                    "again, or move it away to convert the others"
                )
            step = int(fr["step"])
            if last is not None and step <= last:
                raise YadeError(
                    f"{path}: step {step} does not follow the previous frame's "
                    f"{last}; two runs in one folder: give each its own folder"
                )
            ids = fr["ids"].astype(np.int64)
            if writer is None:
                order = np.argsort(ids, kind="stable")
                ref_ids = ids[order]
                radius = fr["radius"][order]
                mass = fr["mass"][order]
                n = ids.size
                if n == 0:
                    raise YadeError(f"{path}: no spheres in the frame; nothing to convert")
                dt = float(fr["dt"])
                period = None if box_len is None else float(box_len[1])
                params = {
                    "dt": dt,
                    "bead_diameter": float(np.median(2 * radius)),
                    "particle_density": float(np.median(mass / (4 / 3 * np.pi * radius**3))),
                    "drum_radius": R,
                    "gravity": gravity,
                    "source": "yade",
                    "source_files": [os.path.abspath(folder)],
                    "source_units": "si",
                    "yade_version": str(meta.get("yade_version", "unknown")),
                    "force_includes_gravity": False,
                    "column_mapping": json.dumps(
                        {
                            "importer": "granflow.readers.yade",
                            "folder": os.path.abspath(folder),
                            "drum_axis": drum_axis,
                            "force_on_id1": meta.get("force_on_id1"),
                        }
                    ),
                }
                edges = None if R is None else np.array([2 * R, period or 0.0, 2 * R])
                if edges is not None and not edges[1]:
                    edges[1] = float(np.ptp(fr["position"][:, perm[1]])) + 2 * radius.max()
                writer = TrajectoryWriter(
                    tmp,
                    overwrite=True,
                    radius=radius,
                    mass=mass,
                    species=np.zeros(n, np.int32),
                    scene_json=params["column_mapping"],
                    parameters=params,
                    period=period,
                    box_edges=edges,
                    angular_velocity=True,
                    observable_units={"force_balance_residual": "N", "force_balance_relative": "1"},
                )
            else:
                order = np.argsort(ids, kind="stable")
                if ids.size != n or not np.array_equal(ids[order], ref_ids):
                    lost = np.setdiff1d(ref_ids, ids)
                    new = np.setdiff1d(ids, ref_ids)
                    raise YadeError(
                        f"{path}: step {step}: the spheres differ from the first frame's "
                        f"({lost.size} missing, first {lost[:1].tolist()}; {new.size} new, "
                        f"first {new[:1].tolist()}); granflow keeps one set of beads: "
                        "convert the frames before bodies were added or erased separately"
                    )
            pos, vel, omega, fdump = (
                fr[name][order][:, perm]
                for name in ("position", "velocity", "angular_velocity", "force")
            )
            # the interactions: ids -> bead indices (-1: not a sphere)
            bead_of = np.full(
                int(max(ids.max(), fr["id1"].max(initial=0), fr["id2"].max(initial=0))) + 1, -1
            )
            bead_of[ref_ids] = np.arange(n)
            i1, i2 = bead_of[fr["id1"]], bead_of[fr["id2"]]
            f1 = -(fr["normal_force"] + fr["shear_force"])[:, perm]  # on id1 (YADE's Law2)
            point = fr["contact_point"][:, perm]
            both = (i1 >= 0) & (i2 >= 0)
            a, b, fp = i1[both], i2[both], f1[both]
            swap = a > b
            a[swap], b[swap] = b[swap], a[swap]
            fp[swap] *= -1.0
            srt = np.lexsort((b, a))
            a, b, fp = a[srt], b[srt], fp[srt]
            branch = pos[a] - pos[b]
            if box_len is not None:
                branch -= box_len * np.round(branch / box_len)
            one = (i1 >= 0) ^ (i2 >= 0)
            first = i1[one] >= 0
            wbead = np.where(first, i1[one], i2[one])
            wbody = np.where(first, fr["id2"][one], fr["id1"][one])
            wforce = np.where(first[:, None], f1[one], -f1[one])
            wbranch = pos[wbead] - point[one]
            wid = np.array(
                [-1 if int(w) in drum else wall_index.get(int(w), -1) for w in wbody], np.int32
            )
            total = np.zeros((n, 3))
            np.add.at(total, a, fp)
            np.add.at(total, b, -fp)
            np.add.at(total, wbead, wforce)
            residual = float(np.abs(fdump - total).max())
            forces = np.concatenate([fp, wforce])
            scale = float(np.median(np.linalg.norm(forces, axis=1))) if len(forces) else 0.0
            rel = residual / scale if scale > 0 else (0.0 if residual == 0 else math.inf)
            residuals.append((step, residual, rel))
            touching = np.zeros(n, bool)
            touching[wbead[wid == -1]] = True
            ke = 0.5 * float(np.sum(mass[:, None] * vel**2)) + 0.5 * float(
                np.sum(0.4 * mass[:, None] * radius[:, None] ** 2 * omega**2)
            )
            writer.append(
                step,
                float(fr["time"]),
                position=pos,
                velocity=vel,
                force=fdump,
                angular_velocity=omega,
                pairs=np.stack([a, b], axis=1).astype(np.int32),
                pair_force=fp,
                pair_branch=branch,
                wall_bead=wbead.astype(np.int32),
                wall_id=wid,
                wall_force=wforce,
                wall_branch=wbranch,
                observables=dict(
                    kinetic_energy=ke,
                    contact_count=a.size,
                    wall_contact_count=wbead.size,
                    head=float(pos[:, 2].max()),
                    shoulder=float(pos[touching, 2].max()) if touching.any() else math.nan,
                    centre_of_mass=(mass[:, None] * pos).sum(0) / mass.sum(),
                    force_balance_residual=residual,
                    force_balance_relative=rel,
                ),
            )
            last = step
        if writer is None:
            raise YadeError(f"{folder}: no readable frame; nothing to convert")
        worst = max(residuals, key=lambda r: r[2])
        notes.append(
            f"force balance (pair + wall records vs O.forces.f, per bead): worst (step "
            f"{worst[0]}) {worst[1]:.3g} N = {worst[2]:.3g} of the median contact force, over "
            f"{len(residuals)} frames."
        )
        notes.append(
            "velocities: YADE's leapfrog mid-step values (t - dt/2) when exported "
            "between InteractionLoop and NewtonIntegrator."
        )
        writer.annotate(
            import_notes="\n".join(notes),
            force_balance_residual_max=max(r[1] for r in residuals),
            force_balance_relative_max=max(r[2] for r in residuals),
        )
        writer.close()
        os.replace(tmp, output)
    except BaseException:
        if writer is not None:
            writer.close()
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    finally:
        bar.close()
    bad = [r for r in residuals if not r[2] <= balance_tolerance]
    if bad:
        worst = max(bad, key=lambda r: r[2])
        warnings.warn(
            f"{folder}: the per-bead force balance is off by more than {balance_tolerance:g} "
            f"of the median contact force in {len(bad)} of {len(residuals)} frame(s) (worst: "
            f"step {worst[0]}, {worst[2]:.3g}). Export between InteractionLoop and "
            "NewtonIntegrator (after it, the positions have moved on), and check that the "
            "contact law applies -(normalForce + shearForce) to id1",
            ForceBalanceWarning,
            stacklevel=2,
        )
    return output


def _main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m granflow.readers.yade", description="granflow's YADE exporter and converter"
    )
    p.add_argument("--exporter", action="store_true", help="print the exporter's path")
    args = p.parse_args(argv)
    if args.exporter:
        print(EXPORTER)
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
