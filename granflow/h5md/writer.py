"""The H5MD trajectory writer (granflow's DEM engine drives it).

A :class:`TrajectoryWriter` writes the layout of :mod:`granflow.h5md.layout`
(``docs/h5md.rst``: H5MD 1.1 plus the declared ``granflow`` module): per-particle time
series under ``/particles/beads``, ragged bead-bead and bead-wall contact lists under
``/contacts``, observables, the scene under ``/parameters`` and a restart checkpoint under
``/granflow`` (:mod:`granflow.h5md.checkpoint`).

Crash safety
------------
The file must stay readable when the run is killed at any instant (``SIGKILL``, a full
queue, a laptop lid). HDF5 offers no journal, so the writer relies on ordering and
flushes:

* **One commit point per snapshot.** The whole file has a single ``step`` and a single
  ``time`` dataset (``/particles/beads/position/step`` and ``.../time``); every other time
  series (velocity, force, box, observables, contacts) holds hard links to them. A snapshot
  first extends and fills every other series, flushes, and only then extends ``step`` and
  ``time`` and flushes again. The number of frames is ``len(step)``; a series longer than
  that holds a partial trailing frame, which readers ignore and :meth:`TrajectoryWriter.resume`
  truncates.
* **Metadata reaches the file only at those flushes.** HDF5's metadata cache normally
  writes dirty entries whenever it fills; the writer turns evictions off, so the on-disk
  structures change only at the ordered flushes.
* **No compressed chunk is ever rewritten.** Per-frame datasets have one frame per chunk,
  written once. The ragged contact lists pack several snapshots into a chunk that is
  rewritten as it fills, so they are stored uncompressed: a compressed chunk that grows is
  moved, and a kill during the move corrupted committed rows in 6 of 30 trials.
* **A double-buffered checkpoint.** ``/granflow/checkpoint_a`` and ``/granflow/checkpoint_b``
  alternate; a slot is marked ``complete`` only after its data is flushed, and the soft
  link ``/granflow/checkpoint`` is moved to it last. Resuming takes the newest complete slot
  and drops the frames written after it, so the continued run recomputes them exactly.

HDF5's SWMR mode was considered and rejected: it forbids creating datasets after the
writer starts (the checkpoint must be rewritten with changing contact counts), and a
crashed SWMR writer leaves the file flagged "open for writing", which ordinary readers
(MDAnalysis's among them) then refuse to open until ``h5clear -s`` is run.

Compression
-----------
Per-particle datasets are chunked one frame per chunk, ``(1, N, 3)``, so reading a frame
is one chunk read. The default filter is gzip level 1 with the byte shuffle: it is part of
every HDF5 build (``lzf`` exists only in h5py, so C and Fortran H5MD tools could not read
the file) and measured sizes and speeds are in ``docs/h5md.rst`` (section *Writer*); see
:data:`COMPRESSION_CHOICES` for the alternatives.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import os
import pathlib
import types
from collections.abc import Iterator, Mapping
from typing import Any

import h5py
import numpy as np

from granflow.errors import DiskFullError, LiveRunError, TrajectoryFormatError

from . import checkpoint as _checkpoint
from ._files import (
    attrs_to_dict,
    decode_attr,
    disk_full_error,
    is_disk_full,
    open_run,
    out_of_space,
    refuse_live,
)
from .layout import (
    BOX,
    BOX_EDGES,
    CHECKPOINT_ROOT,
    CONSTANTS,
    CONTACT_INDEX,
    CONTACT_SCHEMA,
    CONTACTS,
    ELEMENTS,
    GRANFLOW_MODULE,
    GRANFLOW_MODULE_VERSION,
    H5MD,
    H5MD_VERSION,
    OBSERVABLE_SHAPES,
    OBSERVABLE_UNITS,
    OBSERVABLES,
    OPTIONAL_OBSERVABLE_UNITS,
    PARAMETERS,
    PARTICLES,
    REQUIRED_OBSERVABLES,
    SCENE,
    STEP_UNIT,
    TIME_UNIT,
    UNIT_SYSTEM,
    UNITS_MODULE,
    UNITS_MODULE_VERSION,
    contact_path,
    element_path,
    observable_path,
)

__all__ = [
    "TrajectoryWriter",
    "run_annotations",
    "COMPRESSION_CHOICES",
    "DEFAULT_COMPRESSION",
]

#: compression name -> keyword arguments of ``h5py.Group.create_dataset``
COMPRESSION_CHOICES: dict[str, dict[str, Any]] = {
    "none": {},
    "lzf": {"compression": "lzf", "shuffle": True},
    "gzip": {"compression": "gzip", "compression_opts": 1, "shuffle": True},
}
#: the measured best trade (docs/h5md.rst, section Writer)
DEFAULT_COMPRESSION = "gzip"

#: bytes kept free beyond a write's own size (HDF5 metadata rewritten at a flush)
_SPACE_MARGIN = 32 * 1024
_SERIES_CHUNK = 1024  # frames per chunk of scalar/small time series (step, observables)


_ANNOTATIONS: contextvars.ContextVar[Mapping[str, Any]] = contextvars.ContextVar(
    "granflow_run_annotations", default=types.MappingProxyType({})
)


@contextlib.contextmanager
def run_annotations(**attrs) -> Iterator[None]:
    """Extra ``/parameters`` attributes for the trajectories written (or resumed) inside.

    The command line uses it to record what started a run (``duration``, ``command``), so
    that ``granflow simulate --resume run.h5`` knows how long the run is meant to be. The
    engine's own parameters take precedence over annotations of the same name.

    Examples
    --------
    >>> with run_annotations(duration=2.0):
    ...     pass
    """
    token = _ANNOTATIONS.set({**_ANNOTATIONS.get(), **attrs})
    try:
        yield
    finally:
        _ANNOTATIONS.reset(token)


def _compression_kwargs(compression) -> dict[str, Any]:
    if compression is None or compression is False:
        return {}
    if isinstance(compression, str):
        key = compression.lower()
        if key not in COMPRESSION_CHOICES:
            raise ValueError(
                f"compression={compression!r} is not one of {sorted(COMPRESSION_CHOICES)}; "
                "pick one of those, or pass ('gzip', level) with level 0-9"
            )
        return dict(COMPRESSION_CHOICES[key])
    if (
        isinstance(compression, tuple)
        and len(compression) == 2
        and compression[0] == "gzip"
        and isinstance(compression[1], int)
        and 0 <= compression[1] <= 9
    ):
        return {"compression": "gzip", "compression_opts": compression[1], "shuffle": True}
    raise ValueError(
        f"compression={compression!r} is not understood; expected one of "
        f"{sorted(COMPRESSION_CHOICES)}, None, or ('gzip', level) with level 0-9"
    )


def _as_array(name: str, value, shape: tuple, kind: str) -> np.ndarray:
    """Check ``value`` against ``shape`` (None = any length) and dtype kind, return an array.

    kind: "f" float (ints accepted and converted), "i" integer.
    """
    if value is None:
        raise ValueError(f"{name} is missing: expected an array of shape {_shape_text(shape)}")
    arr = np.asarray(value)
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        raise ValueError(f"{name} has shape {arr.shape}; expected {_shape_text(shape)}")
    if kind == "f":
        if arr.dtype.kind not in "fiu" or arr.dtype == np.bool_:
            raise TypeError(f"{name} has dtype {arr.dtype}; expected a real float array")
        return np.ascontiguousarray(arr, dtype=np.float64)
    if kind == "i":
        if arr.dtype.kind not in "iu":
            if arr.size == 0:  # np.asarray([]) is float64: an empty list is fine
                return np.zeros(arr.shape, dtype=np.int32)
            raise TypeError(f"{name} has dtype {arr.dtype}; expected an integer array")
        return np.ascontiguousarray(arr)
    raise AssertionError(kind)


def _shape_text(shape: tuple) -> str:
    return (
        "("
        + ", ".join("M" if s is None else str(s) for s in shape)
        + ("," if len(shape) == 1 else "")
        + ")"
    )


def _check_indices(name: str, arr: np.ndarray, low: int, high: int) -> np.ndarray:
    if arr.size and (int(arr.min()) < low or int(arr.max()) >= high):
        bad = arr[(arr < low) | (arr >= high)]
        raise ValueError(
            f"{name} holds {bad.size} value(s) outside [{low}, {high}) (first: {bad.flat[0]}); "
            "they must index the beads of this trajectory"
        )
    return arr.astype(np.int32, copy=False)


def _attr_value(key: str, value):
    if isinstance(value, (bool, np.bool_)):
        return np.bool_(value)
    if isinstance(value, (int, float, str, np.integer, np.floating)):
        return value
    arr = np.asarray(value)
    if arr.dtype.kind in "biuf" and arr.ndim <= 2 and arr.size <= 4096:
        return arr
    if arr.dtype.kind in "US" and arr.ndim == 1:
        return [str(v) for v in arr]
    raise TypeError(
        f"parameters[{key!r}] = {value!r} cannot be stored as an HDF5 attribute; "
        "expected a number, a string, or a small numeric array"
    )


def _metadata_only_at_flush(f: h5py.File) -> None:
    """Keep HDF5 from writing metadata between our flushes (no metadata cache evictions).

    By default HDF5 evicts dirty metadata (chunk indices, object headers) whenever its
    cache fills, so a kill between two flushes could leave on disk a mix of new structures
    and an old superblock. With evictions off, metadata reaches the file only at our
    ordered flushes. The cache then keeps all of the file's metadata in memory: a few kB
    per snapshot.
    """
    try:
        config = f.id.get_mdc_config()
        config.incr_mode = 0  # H5C_incr__off
        config.decr_mode = 0  # H5C_decr__off
        config.flash_incr_mode = 0  # H5C_flash_incr__off
        config.evictions_enabled = False
        f.id.set_mdc_config(config)
    except (AttributeError, ValueError, RuntimeError):  # an HDF5 without the knobs: flushes only
        pass


class TrajectoryWriter:
    """Write a granflow DEM run as an H5MD 1.1 trajectory (layout: ``docs/h5md.rst``).

    Parameters
    ----------
    path : str or path-like
        File to create.
    radius, mass : array_like, shape (N,)
        Bead radii [m] and masses [kg], positive.
    species : array_like of int, shape (N,)
        Index of each bead's material in the scene.
    scene_json : str
        The scene as JSON text (``Scene.to_json()``), stored in ``/parameters/scene``.
    parameters : dict
        Scalars and small arrays stored as attributes of ``/parameters`` (``bead_diameter``,
        ``particle_density``, ``period``, ``drum_radius``, ``drum_rpm``, ``gravity``, ``dt``,
        ...); a value of None is left out. ``granflow_version`` is added when absent.
    period : float or None
        Periodic length along y [m]; None when y is not periodic.
    box_edges : array_like, shape (3,), or None
        Box edges written at every frame [m] (x and z extent of the drum, y period). None:
        each frame gets the extent of the beads (``max(x + r) - min(x - r)`` per axis).
    angular_velocity : bool
        Whether frames carry angular velocities (scenes with friction).
    overwrite : bool
        Replace an existing file. Default False: an existing file is an error.
    compression : {"lzf", "gzip", "none"} or None or ("gzip", level)
        Filter of the per-frame datasets (see :data:`COMPRESSION_CHOICES`).
    author : str, optional
        ``/h5md/author`` name; defaults to the login name.
    observable_units : dict, optional
        Units of extra observables (the standard ones are known).

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> path = os.path.join(tempfile.mkdtemp(), "two.h5")
    >>> w = TrajectoryWriter(path, radius=[1e-3, 1e-3], mass=[1e-5, 1e-5], species=[0, 0],
    ...                      scene_json="{}", parameters={"dt": 1e-6}, period=None,
    ...                      box_edges=None, angular_velocity=False)
    >>> x = np.array([[0, 0, 0], [0.003, 0, 0]], float)
    >>> w.append(0, 0.0, position=x, velocity=np.zeros((2, 3)), force=np.zeros((2, 3)),
    ...          pairs=np.zeros((0, 2), int), pair_force=np.zeros((0, 3)),
    ...          pair_branch=np.zeros((0, 3)), wall_bead=[], wall_id=[],
    ...          wall_force=np.zeros((0, 3)), wall_branch=np.zeros((0, 3)),
    ...          observables=dict(kinetic_energy=0.0, contact_count=0, wall_contact_count=0,
    ...                           head=0.0, shoulder=np.nan, centre_of_mass=x.mean(0)))
    >>> w.close(); w.n_frames
    1
    """

    def __init__(
        self,
        path,
        *,
        radius,
        mass,
        species,
        scene_json: str,
        parameters: Mapping[str, Any],
        period: float | None,
        box_edges,
        angular_velocity: bool,
        overwrite: bool = False,
        compression=DEFAULT_COMPRESSION,
        author: str | None = None,
        observable_units: Mapping[str, str] | None = None,
    ) -> None:
        self.path = pathlib.Path(path)
        exists = os.path.lexists(self.path)
        if exists and not overwrite:
            raise FileExistsError(
                f"{self.path}: file already exists; pass overwrite=True (granflow simulate "
                "--overwrite) to replace it, resume=True (--resume) to continue the run in "
                "it, or choose another output path"
            )
        if self.path.is_dir():
            raise IsADirectoryError(f"{self.path}: is a directory; give a file path (run.h5)")
        if exists and self.path.exists() and not self.path.is_file():
            raise TrajectoryFormatError(
                f"{self.path}: is not a regular file (a device, a pipe or a socket); a "
                "trajectory is written to a regular file: choose another output path"
            )
        if exists:
            # refuse before touching the file: HDF5's "w" truncates first and asks for the
            # lock after, which destroyed the live run it then failed to lock
            refuse_live(self.path, "overwriting it")
        radius = _as_array("radius", radius, (None,), "f")
        n = radius.shape[0]
        if n == 0:
            raise ValueError("radius is empty: a trajectory needs at least one bead")
        mass = _as_array("mass", mass, (n,), "f")
        species = _as_array("species", species, (n,), "i")
        for name, arr in (("radius", radius), ("mass", mass)):
            if not np.all(np.isfinite(arr) & (arr > 0)):
                raise ValueError(
                    f"{name} must be finite and > 0 for every bead; got min {arr.min()!r}"
                )
        if species.size and species.min() < 0:
            raise ValueError(f"species must be >= 0 (material indices); got {species.min()}")
        if not isinstance(scene_json, str):
            raise TypeError(f"scene_json must be JSON text (str); got {type(scene_json).__name__}")
        if period is not None and not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be a positive length in m or None; got {period!r}")
        if box_edges is not None:
            box_edges = _as_array("box_edges", box_edges, (3,), "f")
        self.n_atoms = n
        self.period = period
        self.angular_velocity = bool(angular_velocity)
        self._box_edges = box_edges
        self._radius = radius
        self._filters = _compression_kwargs(compression)
        self._observable_units = {**OBSERVABLE_UNITS, **OPTIONAL_OBSERVABLE_UNITS}
        self._observable_units.update(observable_units or {})
        self.scene_json = scene_json
        self.parameters = {**_ANNOTATIONS.get(), **dict(parameters)}
        self.checkpoint: dict[str, Any] | None = None

        # an existing file is replaced by renaming a complete new one over it, so that no
        # instant leaves the path empty or truncated
        target = self.path
        need = 3 * radius.nbytes + len(scene_json.encode()) + 2 * _SPACE_MARGIN
        if _free_bytes(self.path.parent) < need:
            raise disk_full_error(self.path, f"creating the file ({need} bytes needed)")
        if exists:
            target = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        tmp_ok = False
        try:
            self._file = h5py.File(target, "w" if exists else "w-")
        except FileExistsError:
            raise FileExistsError(
                f"{self.path}: was created by another process just now; choose another output path"
            ) from None
        except OSError as exc:
            if is_disk_full(exc):
                raise disk_full_error(self.path, "creating the file") from None
            raise
        _metadata_only_at_flush(self._file)
        _install_dealloc_hook()
        try:
            self._create_layout(radius, mass, species, scene_json, self.parameters, author)
            self._file.flush()
            if _free_bytes(target) < _SPACE_MARGIN // 4:  # the flush may have failed unseen
                raise disk_full_error(self.path, "creating the file")
            if exists:
                refuse_live(self.path, "overwriting it")
                os.replace(target, self.path)
            tmp_ok = True
        except (OSError, RuntimeError) as exc:
            if isinstance(exc, DiskFullError):
                raise
            if out_of_space(exc, target):
                raise disk_full_error(self.path, "creating the file") from None
            raise
        finally:
            if not tmp_ok:  # a half-made file would block the next try: remove it
                _close_quietly(self._file)
                target.unlink(missing_ok=True)
        self._abspath = os.path.abspath(self.path)  # a chdir of the caller is no replacement
        self._inode = _inode(self.path)
        self.n_frames = 0
        self.last_step: int | None = None
        self.last_time: float | None = None
        self._observable_names: tuple[str, ...] | None = None

    def _create_layout(self, radius, mass, species, scene_json, parameters, author):
        # the package root holds nothing but the version string: importing it is no
        # dependency on a higher layer
        from granflow import __version__

        f = self._file
        h5md = f.create_group(H5MD)
        h5md.attrs["version"] = np.array(H5MD_VERSION, dtype=np.int32)
        h5md.create_group("author").attrs["name"] = author or _login_name()
        creator = h5md.create_group("creator")
        creator.attrs["name"] = "granflow"
        creator.attrs["version"] = __version__
        units = f.create_group(UNITS_MODULE)
        units.attrs["version"] = np.array(UNITS_MODULE_VERSION, dtype=np.int32)
        units.attrs["system"] = UNIT_SYSTEM
        gmod = f.create_group(GRANFLOW_MODULE)
        gmod.attrs["version"] = np.array(GRANFLOW_MODULE_VERSION, dtype=np.int32)
        gmod.attrs["description"] = (
            "ragged contact lists under /contacts and a restart checkpoint under /granflow; "
            "layout: granflow docs/h5md.rst"
        )

        beads = f.create_group(PARTICLES)
        n = self.n_atoms
        names = [name for name in ELEMENTS if name != "angular_velocity" or self.angular_velocity]
        self._values = {}
        for name in names:
            grp = f.create_group(element_path(name))
            if name == "position":  # the commit point; every other series links to it
                self._series_step = self._create_step_time(grp)
            else:
                self._link_step_time(grp)
            self._values[name] = self._create_frame_value(grp, (n, 3), ELEMENTS[name].unit)
        box = f.create_group(BOX)
        box.attrs["dimension"] = np.int32(3)
        box.attrs["boundary"] = ["none", "periodic" if self.period is not None else "none", "none"]
        edges = f.create_group(BOX_EDGES)
        self._link_step_time(edges)
        self._box_value = self._create_series_value(
            edges, (3,), np.float64, ELEMENTS["position"].unit
        )
        edges.attrs["granflow_source"] = "beads" if self._box_edges is None else "scene"
        for name, arr in (
            ("radius", radius),
            ("mass", mass),
            ("species", species.astype(np.int32)),
        ):
            beads.create_dataset(name, data=arr).attrs["unit"] = CONSTANTS[name][0]

        contacts = f.create_group(CONTACTS)
        contacts.attrs["description"] = (
            "ragged per-snapshot contact lists: rows offset[t]:offset[t]+count[t] belong to "
            "snapshot t. bead_bead: force ON pairs[:, 0] BY pairs[:, 1], branch = x_alpha - "
            "x_beta (minimum image). bead_wall: force ON the bead BY the wall, branch = "
            "x_bead - contact point; wall -1 is the drum, k >= 0 the scene's walls[k]"
        )
        chunk_rows = int(min(max(3 * n, 1024), 1 << 17))
        self._contacts = {}
        for kind, records in CONTACT_SCHEMA.items():
            grp = f.create_group(contact_path(kind))
            self._link_step_time(grp)
            entry = {
                name: self._create_series_value(grp, (), np.int64, "1", name=name)
                for name in CONTACT_INDEX
            }
            for rec in records:
                # uncompressed on purpose: a ragged chunk holds rows of several snapshots
                # and is rewritten as it fills; a compressed chunk changes size, moves, and
                # a kill during the move corrupts rows of snapshots already committed
                # (measured: 6 of 30 SIGKILLs). Uncompressed chunks are rewritten in place
                # with the committed bytes unchanged.
                ds = grp.create_dataset(
                    rec.name,
                    shape=(0, *rec.trailing),
                    maxshape=(None, *rec.trailing),
                    dtype=rec.dtype,
                    chunks=(chunk_rows, *rec.trailing),
                )
                ds.attrs["unit"] = rec.unit
                entry[rec.name] = ds
            self._contacts[kind] = entry
        self._contacts["bead_bead"]["force"].attrs["description"] = (
            "force on pairs[:, 0] by pairs[:, 1]"
        )
        self._contacts["bead_bead"]["branch"].attrs["description"] = (
            "x[pairs[:, 0]] - x[pairs[:, 1]], minimum image"
        )
        self._contacts["bead_wall"]["force"].attrs["description"] = "force on the bead by the wall"
        self._contacts["bead_wall"]["branch"].attrs["description"] = "x_bead - contact point"

        f.create_group(OBSERVABLES)
        self._obs = {}

        params = f.create_group(PARAMETERS)
        parameters.setdefault("granflow_version", __version__)
        if self.period is not None:
            parameters.setdefault("period", float(self.period))
        for key, value in parameters.items():
            if value is None:
                continue
            params.attrs[key] = _attr_value(key, value)
        f.create_dataset(SCENE, data=scene_json, dtype=h5py.string_dtype("utf-8"))
        f.create_group(CHECKPOINT_ROOT)

    def _create_step_time(self, grp: h5py.Group):
        step = grp.create_dataset(
            "step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(_SERIES_CHUNK,)
        )
        step.attrs["unit"] = STEP_UNIT
        time = grp.create_dataset(
            "time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(_SERIES_CHUNK,)
        )
        time.attrs["unit"] = TIME_UNIT
        return step, time

    def _link_step_time(self, grp: h5py.Group) -> None:
        step, time = self._series_step
        grp["step"] = step  # hard links: one commit point for the whole file
        grp["time"] = time

    def _create_frame_value(self, grp, shape, unit):
        ds = grp.create_dataset(
            "value",
            shape=(0, *shape),
            maxshape=(None, *shape),
            dtype=np.float64,
            chunks=(1, *shape),
            fillvalue=np.nan,
            **self._filters,
        )  # NaN fill: a frame whose chunk a reader cannot see is never read as zeros
        ds.attrs["unit"] = unit
        return ds

    def _create_series_value(self, grp, shape, dtype, unit, name="value"):
        ds = grp.create_dataset(
            name,
            shape=(0, *shape),
            maxshape=(None, *shape),
            dtype=dtype,
            chunks=(_SERIES_CHUNK, *shape),
        )
        ds.attrs["unit"] = unit
        return ds

    def append(
        self,
        step: int,
        time: float,
        *,
        position,
        velocity,
        force,
        angular_velocity=None,
        pairs,
        pair_force,
        pair_branch,
        wall_bead,
        wall_id,
        wall_force,
        wall_branch,
        observables: Mapping[str, Any],
        box_edges=None,
    ) -> None:
        """Write one snapshot and flush it.

        Parameters
        ----------
        step : int
            Integrator step, strictly greater than the previous snapshot's.
        time : float
            Simulated time [s], not less than the previous snapshot's.
        position, velocity, force : array_like, shape (N, 3)
            [m], [m s-1], [N] (force: sum of contact forces, without gravity).
        angular_velocity : array_like, shape (N, 3), optional
            [rad s-1]; required exactly when the writer was created with
            ``angular_velocity=True``.
        pairs : array_like of int, shape (M, 2)
            Bead pairs (alpha, beta) with alpha < beta that exerted a force in the step,
            sorted by (alpha, beta), each once.
        pair_force, pair_branch : array_like, shape (M, 3)
            Force on alpha by beta [N]; ``x_alpha - x_beta`` (minimum image) [m].
        wall_bead, wall_id : array_like of int, shape (K,)
            Bead index and wall (-1 drum, k >= 0 ``walls[k]``) of each bead-wall contact.
        wall_force, wall_branch : array_like, shape (K, 3)
            Force on the bead by the wall [N]; ``x_bead - contact point`` [m].
        observables : dict
            ``kinetic_energy`` [J], ``contact_count``, ``wall_contact_count``, ``head`` [m],
            ``shoulder`` [m], ``centre_of_mass`` (3,) [m], plus any extra scalar or array
            series (the same names at every snapshot).
        box_edges : array_like, shape (3,), optional
            Overrides the writer's box edges for this frame [m].
        """
        self._check_open()
        n = self.n_atoms
        step = _as_int("step", step)
        time = float(time)
        if not math.isfinite(time):
            raise ValueError(f"time must be finite; got {time!r} at step {step}")
        if self.last_step is not None:
            if step <= self.last_step:
                raise ValueError(
                    f"step {step} is not after the last written step {self.last_step}; "
                    "snapshot steps must increase"
                )
            if time < self.last_time:
                raise ValueError(
                    f"time {time!r} s at step {step} is before the last written time "
                    f"{self.last_time!r} s"
                )
        frame = {
            "position": _as_array("position", position, (n, 3), "f"),
            "velocity": _as_array("velocity", velocity, (n, 3), "f"),
            "force": _as_array("force", force, (n, 3), "f"),
        }
        if self.angular_velocity:
            frame["angular_velocity"] = _as_array("angular_velocity", angular_velocity, (n, 3), "f")
        elif angular_velocity is not None:
            raise ValueError(
                "angular_velocity was given but this trajectory was created with "
                "angular_velocity=False (the scene does not model rotations)"
            )
        for name, arr in frame.items():
            if not np.isfinite(arr).all():
                bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
                raise ValueError(
                    f"{name} at step {step} is not finite for {bad.size} bead(s) (first: bead "
                    f"{bad[0]}); the integration became unstable: reduce dt"
                )
        pairs = _check_indices("pairs", _as_array("pairs", pairs, (None, 2), "i"), 0, n)
        m = pairs.shape[0]
        if m and not (pairs[:, 0] < pairs[:, 1]).all():
            bad = np.flatnonzero(pairs[:, 0] >= pairs[:, 1])
            raise ValueError(
                f"pairs row {bad[0]} is {pairs[bad[0]].tolist()}: each pair must be listed "
                f"once as (alpha, beta) with alpha < beta ({bad.size} row(s) are not)"
            )
        if m > 1:
            a, b = pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)
            key = a * n + b
            if not (key[1:] > key[:-1]).all():
                k = int(np.flatnonzero(key[1:] <= key[:-1])[0])
                raise ValueError(
                    f"pairs rows {k} and {k + 1} ({pairs[k].tolist()}, {pairs[k + 1].tolist()}) "
                    "are out of order or repeated; the layout lists pairs sorted by (alpha, "
                    "beta), each once: sort them (numpy.lexsort((beta, alpha)))"
                )
        pair_force = _as_array(f"pair_force (for {m} pairs)", pair_force, (m, 3), "f")
        pair_branch = _as_array(f"pair_branch (for {m} pairs)", pair_branch, (m, 3), "f")
        wall_bead = _check_indices(
            "wall_bead", _as_array("wall_bead", wall_bead, (None,), "i"), 0, n
        )
        k = wall_bead.shape[0]
        wall_id = _as_array(f"wall_id (for {k} wall contacts)", wall_id, (k,), "i")
        if k and wall_id.min() < -1:
            raise ValueError(f"wall_id must be -1 (drum) or a wall index >= 0; got {wall_id.min()}")
        wall_id = wall_id.astype(np.int32, copy=False)
        wall_force = _as_array(f"wall_force (for {k} wall contacts)", wall_force, (k, 3), "f")
        wall_branch = _as_array(f"wall_branch (for {k} wall contacts)", wall_branch, (k, 3), "f")
        obs = self._check_observables(observables)
        if box_edges is not None:
            edges = _as_array("box_edges", box_edges, (3,), "f")
        elif self._box_edges is not None:
            edges = self._box_edges
        else:
            p = frame["position"]
            r = self._radius[:, None]
            edges = (p + r).max(axis=0) - (p - r).min(axis=0)
            if self.period is not None:
                edges[1] = self.period

        self._check_same_file()
        self._check_space(frame, {"bead_bead": pairs.shape[0], "bead_wall": wall_bead.shape[0]})
        seen = _DEALLOC_ENOSPC[0]
        try:
            self._write_frame(
                step,
                time,
                frame,
                edges,
                obs,
                pairs,
                pair_force,
                pair_branch,
                wall_bead,
                wall_id,
                wall_force,
                wall_branch,
            )
        except (OSError, RuntimeError) as exc:
            if out_of_space(exc, self.path):
                self._abandon_broken(exc)
                raise disk_full_error(self.path, f"writing the frame of step {step}") from None
            raise
        if _DEALLOC_ENOSPC[0] != seen:  # a write that h5py reported only at a dealloc
            self._abandon_broken()
            raise disk_full_error(self.path, f"writing the frame of step {step}")

    def _write_frame(
        self,
        step,
        time,
        frame,
        edges,
        obs,
        pairs,
        pair_force,
        pair_branch,
        wall_bead,
        wall_id,
        wall_force,
        wall_branch,
    ) -> None:
        t = self.n_frames
        self._truncate_partial(t)
        # 1. every series but step/time: a kill from here to the commit leaves a partial
        #    trailing frame that len(step) excludes
        for name, arr in frame.items():
            ds = self._values[name]
            ds.resize(t + 1, axis=0)
            ds[t] = arr
        self._box_value.resize(t + 1, axis=0)
        self._box_value[t] = edges
        for kind, rows in (
            ("bead_bead", {"pairs": pairs, "force": pair_force, "branch": pair_branch}),
            (
                "bead_wall",
                {"bead": wall_bead, "wall": wall_id, "force": wall_force, "branch": wall_branch},
            ),
        ):
            entry = self._contacts[kind]
            start = 0 if t == 0 else int(entry["offset"][t - 1] + entry["count"][t - 1])
            count = next(iter(rows.values())).shape[0]
            for name, arr in rows.items():
                ds = entry[name]
                ds.resize(start + count, axis=0)
                if count:
                    ds[start : start + count] = arr
            for name, value in (("offset", start), ("count", count)):
                entry[name].resize(t + 1, axis=0)
                entry[name][t] = value
        for name, value in obs.items():
            ds = self._obs[name]
            ds.resize(t + 1, axis=0)
            ds[t] = value
        self._file.flush()
        # 2. the commit: step and time (hard-linked everywhere)
        step_ds, time_ds = self._series_step
        step_ds.resize(t + 1, axis=0)
        time_ds.resize(t + 1, axis=0)
        step_ds[t] = step
        time_ds[t] = time
        self._file.flush()
        self.n_frames = t + 1
        self.last_step = step
        self.last_time = time

    def _check_observables(self, observables: Mapping[str, Any]) -> dict[str, np.ndarray]:
        if not isinstance(observables, Mapping):
            raise TypeError(
                f"observables must be a dict of name -> value; got {type(observables).__name__}"
            )
        missing = [name for name in REQUIRED_OBSERVABLES if name not in observables]
        if missing:
            raise ValueError(
                f"observables lack {missing}; every snapshot needs {list(REQUIRED_OBSERVABLES)}"
            )
        out = {}
        for name, value in observables.items():
            if not isinstance(name, str) or not name or "/" in name:
                raise ValueError(f"observable name {name!r} must be a non-empty string without '/'")
            arr = np.asarray(value)
            if arr.dtype.kind not in "biuf":
                raise TypeError(f"observables[{name!r}] has dtype {arr.dtype}; expected numbers")
            want = OBSERVABLE_SHAPES.get(name, () if name in OBSERVABLE_UNITS else None)
            if want is not None and arr.shape != want:
                raise ValueError(f"observables[{name!r}] has shape {arr.shape}; expected {want}")
            out[name] = arr
        names = tuple(sorted(out))
        if self._observable_names is None:
            if not self._obs:
                self._create_observables(out)
            self._observable_names = tuple(sorted(self._obs))
        if names != self._observable_names:
            raise ValueError(
                f"observables {list(names)} differ from those of the earlier snapshots "
                f"{list(self._observable_names)}; give the same names at every snapshot"
            )
        for name, arr in out.items():
            ds = self._obs[name]
            if arr.shape != ds.shape[1:]:
                raise ValueError(
                    f"observables[{name!r}] has shape {arr.shape}; earlier snapshots had {ds.shape[1:]}"
                )
        return out

    def _create_observables(self, values: dict[str, np.ndarray]) -> None:
        for name, arr in values.items():
            grp = self._file.create_group(observable_path(name))
            self._link_step_time(grp)
            dtype = np.int64 if arr.dtype.kind in "biu" else np.float64
            self._obs[name] = self._create_series_value(
                grp, arr.shape, dtype, self._observable_units.get(name, "1")
            )

    def _truncate_partial(self, t: int) -> None:
        """Cut every series back to ``t`` frames (after a failed append, or on resume)."""
        for ds in [*self._values.values(), self._box_value, *self._obs.values()]:
            if ds.shape[0] > t:
                ds.resize(t, axis=0)
        for entry in self._contacts.values():
            rows = 0 if t == 0 else int(entry["offset"][t - 1] + entry["count"][t - 1])
            for name, ds in entry.items():
                limit = t if name in ("offset", "count") else rows
                if ds.shape[0] > limit:
                    ds.resize(limit, axis=0)
        for ds in self._series_step:
            if ds.shape[0] > t:
                ds.resize(t, axis=0)

    def write_checkpoint(self, state: Mapping[str, Any]) -> None:
        """Store the integrator state after the last snapshot, replacing the previous one.

        Parameters
        ----------
        state : dict
            Arrays, ints, floats, bools or strings (positions, velocities, angular
            velocities, tangential springs and their pair list, ``step``, ``time``, ...).
            ``state["step"]`` must equal the step of the last appended snapshot: resuming
            continues from it and drops any snapshot written after it.
        """
        self._check_open()
        if not isinstance(state, Mapping):
            raise TypeError(f"state must be a dict; got {type(state).__name__}")
        if "step" not in state:
            raise ValueError("state lacks 'step' (the integrator step it was taken at)")
        cstep = _as_int("state['step']", state["step"])
        if self.last_step is not None and cstep != self.last_step:
            raise ValueError(
                f"checkpoint step {cstep} differs from the last snapshot's step "
                f"{self.last_step}; write the checkpoint right after append()"
            )
        self._check_same_file()
        nbytes = sum(np.asarray(v).nbytes for v in state.values())
        self._require_space(nbytes, "writing the checkpoint")
        seen = _DEALLOC_ENOSPC[0]
        try:
            _checkpoint.write_checkpoint(self._file, state, cstep)
        except (OSError, RuntimeError) as exc:
            if out_of_space(exc, self.path):
                self._abandon_broken(exc)
                raise disk_full_error(
                    self.path, f"writing the checkpoint of step {cstep}"
                ) from None
            raise
        if _DEALLOC_ENOSPC[0] != seen:  # a write that h5py reported only at a dealloc
            self._abandon_broken()
            raise disk_full_error(self.path, f"writing the checkpoint of step {cstep}")
        self.checkpoint = dict(state)

    @classmethod
    def resume(cls, path) -> TrajectoryWriter:
        """Reopen a trajectory to append to it, after a finished or a killed run.

        Frames written after the newest complete checkpoint, and any partial trailing
        frame, are removed, so the continued run rewrites them.

        Parameters
        ----------
        path : str or path-like
            A granflow H5MD file.

        Returns
        -------
        TrajectoryWriter
            With ``scene_json`` (str), ``checkpoint`` (dict, the state to continue from),
            ``n_frames``, ``last_step``, ``last_time`` and ``parameters`` (dict) set.

        Raises
        ------
        TrajectoryFormatError
            When the file is not a granflow trajectory or holds no complete checkpoint.
        """
        path = pathlib.Path(path)
        f = open_run(path, "r+")
        try:
            self = cls.__new__(cls)
            self._bind(path, f)
        except BaseException:
            f.close()
            raise
        return self

    def _bind(self, path: pathlib.Path, f: h5py.File) -> None:
        self.path = path
        self._file = f
        _metadata_only_at_flush(f)
        _install_dealloc_hook()
        try:
            beads = f[PARTICLES]
            position = f[element_path("position")]
            self._series_step = (position["step"], position["time"])
            self._values = {
                name: f[element_path(name)]["value"] for name in ELEMENTS if name in beads
            }
            self._box_value = f[BOX_EDGES]["value"]
            self._radius = beads["radius"][()]
            self._contacts = {}
            for kind, records in CONTACT_SCHEMA.items():
                grp = f[contact_path(kind)]
                self._contacts[kind] = {
                    name: grp[name] for name in (*CONTACT_INDEX, *(rec.name for rec in records))
                }
            self.scene_json = f[SCENE].asstr()[()]
        except (KeyError, TypeError, ValueError, RuntimeError, UnicodeError) as exc:
            # a dangling link (KeyError), a loop (RuntimeError), a group for a dataset
            # (TypeError), a non-UTF-8 scene (UnicodeDecodeError)
            raise TrajectoryFormatError(
                f"{path}: lacks a readable dataset of the granflow layout "
                f"({type(exc).__name__}: {exc}); the file was not written by "
                "granflow.simulate or was damaged"
            ) from None
        for key, value in _ANNOTATIONS.get().items():  # e.g. a longer duration asked on resume
            if value is not None:
                f[PARAMETERS].attrs[key] = _attr_value(key, value)
        self.parameters = attrs_to_dict(f[PARAMETERS].attrs)
        self.n_atoms = int(self._radius.shape[0])
        self.angular_velocity = "angular_velocity" in self._values
        boundary = decode_attr(f[BOX].attrs["boundary"])
        self.period = self.parameters.get("period") if boundary[1] == "periodic" else None
        source = decode_attr(f[BOX_EDGES].attrs.get("granflow_source", "scene"))
        self._box_edges = (
            self._box_value[0] if source == "scene" and self._box_value.shape[0] else None
        )
        self._filters = {
            k: v
            for k, v in (
                ("compression", self._values["position"].compression),
                ("compression_opts", self._values["position"].compression_opts),
                ("shuffle", self._values["position"].shuffle),
            )
            if v
        }
        self._obs = {name: grp["value"] for name, grp in f[OBSERVABLES].items()}
        self._observable_units = {
            name: decode_attr(ds.attrs.get("unit", "1")) for name, ds in self._obs.items()
        }
        self._observable_names = tuple(sorted(self._obs)) if self._obs else None

        # validated before any kernel sees it (issue 14 row 7)
        cstep, slot_path, state = _checkpoint.usable_slot(f, path)
        _checkpoint.check_other_slot(f, path, slot_path)
        steps = self._series_step[0][()]
        keep = int(np.searchsorted(steps, cstep, side="right"))
        if keep == 0 or steps[keep - 1] != cstep:
            raise TrajectoryFormatError(
                f"{path}: its checkpoint is at step {cstep} but no snapshot has that step "
                f"(snapshots: {steps[:3].tolist()}...{steps[-3:].tolist()}); the file is "
                "inconsistent, start the run again with --overwrite"
            )
        self._truncate_partial(keep)
        _checkpoint.point_link(f, slot_path)
        f.flush()
        self.checkpoint = state
        self.n_frames = keep
        self.last_step = int(steps[keep - 1])
        self.last_time = float(self._series_step[1][keep - 1])
        self._abspath = os.path.abspath(path)
        self._inode = _inode(path)

    def _check_open(self) -> None:
        if not self._file:
            raise ValueError(f"{self.path}: the trajectory writer is closed")

    def annotate(self, **attrs) -> None:
        """Add attributes to ``/parameters``: values known only at the end of a run or import.

        They reach the file at the next :meth:`flush` or :meth:`close`, like every other
        metadata change (the crash-safety ordering of the module docstring).

        Parameters
        ----------
        **attrs
            Numbers, strings or small numeric arrays, stored as HDF5 attributes.
        """
        self._check_open()
        params = self._file[PARAMETERS].attrs
        for key, value in attrs.items():
            params[key] = _attr_value(key, value)

    def _check_same_file(self) -> None:
        """Stop when the path no longer names our file (replaced or deleted under us)."""
        now = _inode(getattr(self, "_abspath", self.path))
        if now != getattr(self, "_inode", now):
            self._abandon()
            what = "deleted" if now is None else "replaced by another file"
            raise LiveRunError(
                f"{self.path}: was {what} while this run wrote it; the frames written so "
                "far are lost with the old file. Fix: never overwrite or delete a running "
                "run's file; start the run again (or resume another copy)"
            )

    def _require_space(self, nbytes: int, when: str) -> None:
        """Refuse, before writing, a write the file system has no room for.

        A write that fails half-way leaves HDF5's metadata half-flushed; refusing it while
        the last commit is intact keeps every committed frame readable and resumable.
        """
        free = _free_bytes(self.path)
        # the raw bytes (compression only shrinks them) plus room for the chunk indices
        # and object headers HDF5 rewrites at a flush
        need = nbytes + _SPACE_MARGIN
        if free < need:
            self._abandon()
            raise disk_full_error(self.path, f"{when} ({free} bytes free, {need} needed)")

    def _check_space(self, frame: dict, n_contacts: dict[str, int]) -> None:
        """Refuse a frame whose new chunks do not fit (HDF5 allocates whole chunks)."""
        t = self.n_frames
        grow = [
            (ds, t + 1)
            for ds in (
                *self._values.values(),
                self._box_value,
                *self._obs.values(),
                *self._series_step,
            )
        ]
        for kind, entry in self._contacts.items():
            rows = 0 if t == 0 else int(entry["offset"][t - 1] + entry["count"][t - 1])
            for name, ds in entry.items():
                grow.append((ds, t + 1 if name in CONTACT_INDEX else rows + n_contacts[kind]))
        nbytes = 0
        for ds, length in grow:
            rows = ds.chunks[0] if ds.chunks else max(length, 1)
            new_chunks = -(-length // rows) - -(-ds.shape[0] // rows)
            if new_chunks > 0:
                nbytes += (
                    new_chunks
                    * rows
                    * int(np.prod(ds.shape[1:], dtype=np.int64))
                    * ds.dtype.itemsize
                )
        self._require_space(nbytes, "writing a frame")

    def _abandon(self) -> None:
        """Close the file without another flush after a failed or refused write.

        HDF5 flushes on close; after ENOSPC that flush fails again, and h5py's
        dealloc of the broken file crashed the interpreter (SIGSEGV). Turning the
        metadata cache's writes off first is not possible, so the file id is closed
        once, its errors swallowed, and the writer is marked closed.
        """
        f = getattr(self, "_file", None)
        if f is None:
            return
        _close_quietly(f)

    def _abandon_broken(self, exc: BaseException | None = None) -> None:
        """Give up a file whose write failed inside HDF5 (an unforeseen ENOSPC).

        HDF5 2.0 cannot close such a file: its close flushes again, fails, and crashes
        (SIGSEGV, with or without free space again). Its descriptor is pointed at
        /dev/null first, so that nothing HDF5 still writes reaches the real file (which
        stays as the last flush left it: measured readable, with its committed frames
        and checkpoint, where writing on had left an "addr overflow" file), and the
        handle is kept, never closed: HDF5's own clean-up at exit may still crash.
        """
        f = getattr(self, "_file", None)
        if not f:
            return
        try:
            fd = f.id.get_vfd_handle()
            null = os.open(os.devnull, os.O_RDWR)
            try:
                os.dup2(null, fd)
            finally:
                os.close(null)
        except (OSError, RuntimeError, ValueError, AttributeError):
            pass
        # every h5py object of the writer is kept alive: releasing one flushes again
        # (and the failed write's frames, whose locals hold datasets of the file)
        _BROKEN_FILES.append((dict(self.__dict__), exc))
        self._file = _ClosedFile()
        _guard_exit()

    def flush(self) -> None:
        """Push everything written so far to the operating system."""
        self._check_open()
        self._file.flush()

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        if getattr(self, "_file", None) and self._file:
            if _free_bytes(self.path) < _SPACE_MARGIN // 4:
                # a write failed unseen (h5py reports some only at dealloc); a flush now
                # would crash HDF5 (SIGSEGV measured), so the file is left as last committed
                self._abandon()
                raise disk_full_error(self.path, "closing the file")
            try:
                self._file.flush()
            except (OSError, RuntimeError) as exc:
                if out_of_space(exc, self.path):
                    self._abandon_broken(exc)
                    raise disk_full_error(self.path, "closing the file") from None
                self._abandon()
                raise
            self._file.close()

    @property
    def observable_names(self) -> tuple[str, ...] | None:
        """The observables every snapshot of this file carries (None before the first)."""
        return self._observable_names

    @property
    def closed(self) -> bool:
        return not self._file

    def __enter__(self) -> TrajectoryWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self.closed else "open"
        return f"<TrajectoryWriter {str(self.path)!r}: {self.n_atoms} beads, {self.n_frames} frames, {state}>"


#: h5py files whose close would crash HDF5 (see TrajectoryWriter._abandon_broken)
_BROKEN_FILES: list = []
#: ENOSPC errors h5py reported only at a dealloc (a write that failed unseen), counted
_DEALLOC_ENOSPC = [0]
_HOOK_INSTALLED = [False]
_EXIT_GUARDED = [False]


def _from_h5py_dealloc(unraisable) -> bool:
    where = repr(unraisable.object)
    if "h5py" in where and "dealloc" in where:
        return True
    tb = unraisable.exc_traceback
    code = tb.tb_frame.f_code if tb is not None else None
    return code is not None and "h5py" in code.co_filename and "dealloc" in code.co_name


def _install_dealloc_hook() -> None:
    """Route h5py's dealloc errors of a full disk to the writer instead of stderr.

    h5py reports some failed writes only when it releases a dataset ("Exception ignored
    in ObjectID.__dealloc__"), and the ids of a file abandoned after ENOSPC fail to
    release ("Can't decrement id ref count"): both are expected there, so they are counted
    (the writer turns a count into :class:`DiskFullError`) and kept off stderr; every other
    unraisable error goes to the previous hook.
    """
    if _HOOK_INSTALLED[0]:
        return
    _HOOK_INSTALLED[0] = True
    import sys

    previous = sys.unraisablehook

    def hook(unraisable):
        if _from_h5py_dealloc(unraisable):
            if is_disk_full(unraisable.exc_value):
                _DEALLOC_ENOSPC[0] += 1
                return
            if _BROKEN_FILES:
                return
        previous(unraisable)

    sys.unraisablehook = hook
    # Cython prints the traceback of a dealloc error through sys.excepthook first
    previous_excepthook = sys.excepthook

    def excepthook(exc_type, exc_value, tb):
        if _expected_dealloc_error(exc_value, tb):
            return
        previous_excepthook(exc_type, exc_value, tb)

    sys.excepthook = excepthook


def _expected_dealloc_error(exc_value, tb) -> bool:
    """An h5py dealloc error of a full disk, or of a file abandoned after one."""
    code = tb.tb_frame.f_code if tb is not None else None
    if code is None or "h5py" not in code.co_filename or "dealloc" not in code.co_name:
        return False
    return is_disk_full(exc_value) or bool(_BROKEN_FILES)


def _guard_exit() -> None:
    """Keep HDF5's own exit clean-up from crashing on an abandoned file (SIGSEGV).

    HDF5 closes every open id in its C ``atexit`` handler; for a file whose flush failed
    with ENOSPC that close crashes in ``H5D_close`` (HDF5 2.0, measured under gdb). An
    ``on_exit`` handler registered after HDF5's runs before it and ends the process with
    ``_exit(status)``, the status the interpreter exits with (1 for an uncaught error, 2
    from the CLI): Python's own finalisation (its streams flushed, its ``atexit``
    functions) has run by then. Without glibc's ``on_exit``, a Python ``atexit`` function
    ends an interpreter that stops on an uncaught exception with status 1.
    """
    if _EXIT_GUARDED[0]:
        return
    _EXIT_GUARDED[0] = True
    import ctypes

    # the abandoned objects must outlive the interpreter's clean-up (their release fails)
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(_BROKEN_FILES))

    try:
        libc = ctypes.CDLL(None)
        on_exit, exit_now = libc.on_exit, libc._exit
    except (OSError, AttributeError):
        import atexit

        atexit.register(_exit_after_uncaught)
        return
    on_exit.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    on_exit.restype = ctypes.c_int
    # _exit(int) called as fn(int status, void *arg): the status is the first argument
    on_exit(ctypes.cast(exit_now, ctypes.c_void_p), None)


def _exit_after_uncaught() -> None:
    import sys

    if getattr(sys, "last_value", None) is not None:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError, AttributeError):
                pass
        os._exit(1)


class _ClosedFile:
    """Stands for an abandoned h5py file: false, like a closed one."""

    def __bool__(self) -> bool:
        return False


def _free_bytes(path) -> float:
    """Bytes free for an unprivileged writer on the file system of ``path`` (inf: unknown)."""
    try:
        st = os.statvfs(path)
    except (OSError, AttributeError):  # no statvfs (Windows): rely on the write errors
        return math.inf
    return st.f_bavail * st.f_frsize


def _inode(path) -> tuple[int, int] | None:
    """(device, inode) of ``path``: how a writer notices that its file was replaced."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


def _close_quietly(f) -> None:
    """Close an h5py file after a failed write without letting a second error escape."""
    try:
        f.close()
    except Exception:  # noqa: BLE001 - the first error is the one to report
        pass


def _as_int(name: str, value) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer; got {value!r}")
    return int(value)


def _login_name() -> str:
    for key in ("USER", "LOGNAME", "USERNAME"):
        if os.environ.get(key):
            return os.environ[key]
    return "unknown"
