"""xarray backend: ``xr.open_dataset("run.h5", engine="granflow")`` -> lazy continuum fields.

Opening reads only metadata (the step/time arrays, ``/parameters``, shapes and units);
no frame is read and nothing is binned. Every variable is a lazy
:class:`~xarray.backends.BackendArray` whose ``_raw_indexing_method`` computes only the
requested frames: it bins them (:func:`granflow.fields.frame_moments`, numba), derives the
fields (:func:`granflow.fields.derive`) and keeps the per-frame results in a small cache
shared by all variables of the file, so asking for ``density`` then ``pressure`` of the
same frames bins them once. With ``chunks=`` xarray wraps the same arrays in dask; on a
``dask.distributed`` cluster each worker process keeps its own cache (the backend arrays
pickle as the file name and the options, and unpickle to one shared per-process object).

The variables, their dims, dtypes and attributes come from a *template*: the moments of
an empty frame on the same grid, derived, so the schema is known without reading data.
"""

from __future__ import annotations

import math
import operator
import os
import threading
import warnings
import weakref
from collections import OrderedDict

import numpy as np
import xarray as xr
from xarray.backends import BackendArray, BackendEntrypoint
from xarray.core import indexing

from granflow.errors import (
    EscapedBeadsWarning,
    FieldCacheWarning,
    GridSizeError,
    MissingParameterError,
    ShapeMismatchError,
    TrajectoryError,
)
from granflow.fields import (
    Grid,
    derive,
    derive_arrays,
    frame_moments_start,
    moments_to_dataset,
    stack_moments,
)
from granflow.h5md import H5MDSource, is_h5md
from granflow.h5md.layout import OUTSIDE_DRUM

__all__ = ["GranflowBackendEntrypoint", "FieldSource"]


def _default_cache_bytes() -> int:
    """A quarter of the physical memory, between 256 MiB and 4 GiB."""
    try:
        phys = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        phys = 2**32
    return int(min(4 * 2**30, max(256 * 2**20, phys // 4)))


#: default memory for cached per-frame fields (bytes): a quarter of RAM, 256 MiB..4 GiB
DEFAULT_CACHE_BYTES = _default_cache_bytes()
#: frames binned and derived together when a request misses the cache
BLOCK_FRAMES = 16
#: a /parameters attribute with more values than this (a per-bead array) is not copied to
#: the Dataset's attributes; gravity (3) and the like are
MAX_ATTR_VALUES = 16

_REGISTRY: weakref.WeakValueDictionary[tuple, FieldSource] = weakref.WeakValueDictionary()
_REGISTRY_LOCK = threading.Lock()
#: templates (the empty frame's Dataset) of recent opens, by registry key: a file opened
#: again unchanged, with the same options, skips the template's ~8 ms of xarray
_TEMPLATES: OrderedDict[tuple, tuple[str, xr.Dataset]] = OrderedDict()
_TEMPLATES_SIZE = 16
_TEMPLATES_LOCK = threading.Lock()  # not _REGISTRY_LOCK: unpickling holds it in __init__


def _positive(name: str, value, path: str, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise MissingParameterError(
            f"{path}: {name} = {value!r}; expected a positive number in {unit}."
        )
    return v


def _check_period(period: float, backend, where: str) -> float:
    """A periodic length shorter than a bead is a damaged file (1e-30 m gave phi = 4e27)."""
    d = (
        2 * float(np.max(backend.radius))
        if backend.radius is not None
        else float(backend.bead_diameter)
    )
    if not (math.isfinite(period) and period > 0 and period >= d):
        raise ShapeMismatchError(
            f"{backend.path}: the period from {where} is {period!r} m, shorter than a bead "
            f"({d!r} m). Fix: correct the period in the file, or give the radii it was run with."
        )
    return period


#: the largest bin grid granflow.open plans, as a fraction of the machine's memory
_GRID_MEMORY_FRACTION = 0.25
#: bytes of one bin over all the variables of one frame (moments and fields, float64)
_BYTES_PER_BIN = 64 * 8


def _check_grid_size(width: float, height: float, b: float, path: str) -> None:
    """Refuse a grid larger than memory before it is allocated (a 52 TiB MemoryError)."""
    try:
        nx, nz = math.ceil(float(width) / b) + 1, math.ceil(float(height) / b) + 1
    except (OverflowError, ValueError, ZeroDivisionError):
        nx = nz = math.inf
    try:
        memory = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        memory = 16 << 30
    need = nx * nz * _BYTES_PER_BIN
    if not need <= _GRID_MEMORY_FRACTION * memory:
        raise GridSizeError(
            f"{path}: the bin grid would be {nx} x {nz} bins ({need / 2**30:.3g} GiB per "
            f"frame, more than {_GRID_MEMORY_FRACTION:.0%} of this machine's "
            f"{memory / 2**30:.3g} GiB); the drum radius or extent in the file is "
            f"{width:.3g} m across for bins of {b:.3g} m. Fix: check drum_radius in "
            "/parameters, or pass extent= or a larger bin_size"
        )


def _frames_index(frames, n_frames: int, path: str) -> np.ndarray:
    allf = np.arange(n_frames)
    if frames is None:
        return allf
    try:
        idx = (
            allf[frames] if isinstance(frames, slice) else allf[np.asarray(frames, dtype=np.int64)]
        )
    except IndexError:
        raise IndexError(
            f"{path}: frames={frames!r} selects frames outside 0..{n_frames - 1}; the file "
            f"has {n_frames} frames."
        ) from None
    return np.atleast_1d(idx)


def _get_field_source(key: tuple, kwargs: dict) -> FieldSource:
    """One FieldSource per (file, options) per process (unpickling lands here)."""
    with _REGISTRY_LOCK:
        obj = _REGISTRY.get(key)
        if obj is None:
            obj = FieldSource(**kwargs)
            _REGISTRY[key] = obj
        return obj


class FieldSource:
    """Per-file state of a lazy field Dataset: source, grid, template and frame cache.

    Parameters are those of :func:`granflow.open` (see there).
    """

    def __init__(
        self,
        path,
        *,
        bin_size: float = 2.5,
        bead_diameter: float | None = None,
        particle_density: float | None = None,
        frames=None,
        method: str = "full",
        min_count: int = 4,
        kinetic_stress: str = "mean",
        shear_rate: str = "in_plane",
        units: dict | None = None,
        particle_group: str | None = None,
        extent=None,
        wall_contacts: bool = True,
        cache_bytes: int = DEFAULT_CACHE_BYTES,
        source=None,
    ):
        self.path = os.fspath(path)
        self._kwargs = dict(
            path=self.path,
            bin_size=bin_size,
            bead_diameter=bead_diameter,
            particle_density=particle_density,
            frames=frames if not isinstance(frames, np.ndarray) else frames.tolist(),
            method=method,
            min_count=min_count,
            kinetic_stress=kinetic_stress,
            shear_rate=shear_rate,
            units=units,
            particle_group=particle_group,
            extent=extent,
            wall_contacts=wall_contacts,
            cache_bytes=cache_bytes,
        )
        if source is not None:  # an H5MDSource-like adapter (readers._universe_source)
            self._kwargs["source"] = source
        if method not in ("full", "componentwise"):
            raise ValueError(
                f"{self.path}: method={method!r}; expected 'full' (multivariate least "
                "squares, unbiased) or 'componentwise' (the reference's 1-D regressions)."
            )
        if kinetic_stress not in ("mean", "regression"):
            raise ValueError(
                f"{self.path}: kinetic_stress={kinetic_stress!r}; expected 'mean' (about the "
                "bin's mean velocity) or 'regression' (about its velocity regression)."
            )
        if shear_rate not in ("in_plane", "full"):
            raise ValueError(
                f"{self.path}: shear_rate={shear_rate!r}; expected 'in_plane' (the (x, z) "
                "block of D) or 'full' (the whole tensor)."
            )
        self.method = method
        self.min_count = int(min_count)
        self.kinetic_stress = kinetic_stress
        self.shear_rate = shear_rate
        self.wall_contacts = bool(wall_contacts)
        self.source = (
            source
            if source is not None
            else H5MDSource(self.path, units=units, particle_group=particle_group)
        )
        src = self.source
        self.notes: list[str] = []
        params = src.parameters
        self.parameters = params

        # scene constants: from the call, else the file's /parameters, else an error
        d = bead_diameter if bead_diameter is not None else params.get("bead_diameter")
        rho = particle_density if particle_density is not None else params.get("particle_density")
        for name, val, unit in (("bead_diameter", d, "m"), ("particle_density", rho, "kg m-3")):
            if val is None:
                raise MissingParameterError(
                    f"{self.path}: the file has no /parameters attribute '{name}' and none "
                    f"was given; granflow needs it ({unit}) for the bin size and the "
                    f"inertial number. Fix: granflow.open({os.path.basename(self.path)!r}, "
                    f"{name}=...) in {unit}."
                )
        self.bead_diameter = _positive("bead_diameter", d, self.path, "m")
        self.particle_density = _positive("particle_density", rho, self.path, "kg m-3")
        self.bin_size = _positive("bin_size", bin_size, self.path, "bead diameters")

        self.radius = src.radius
        self.mass = src.mass
        if self.mass is None:
            r = (
                self.radius
                if self.radius is not None
                else np.full(src.n_atoms, self.bead_diameter / 2)
            )
            self.mass = self.particle_density * (4.0 / 3.0) * np.pi * r**3
            self.notes.append(
                "masses: the file has none; m = particle_density * pi d^3 / 6 "
                f"(d = {self.bead_diameter:g} m{', from the radii' if self.radius is not None else ''})."
            )
        if self.radius is None and bead_diameter is not None:
            # the caller's d already gives every bead its mass; it gives its volume as well
            self.radius = np.full(src.n_atoms, self.bead_diameter / 2)
            self.notes.append(
                "radii: the file has none; every bead has the given bead_diameter "
                f"d = {self.bead_diameter:g} m (packing_fraction from it)."
            )
        if "velocity" not in src.elements:
            self.notes.append("velocities: the file has none (fields from velocities absent).")

        # positions read at open (frame 0's extent, the last frame's escaped beads), by
        # file frame, kept for that frame's binning instead of a second HDF5 read
        self._positions_read: dict[int, np.ndarray] = {}
        self.period = self._period()
        self.grid = self._grid(extent)
        self.frames = _frames_index(frames, src.n_frames, self.path)
        self._note_escaped(drum=self.parameters.get("drum_radius") is not None and extent is None)
        self._note_froude()
        if src.n_frames == 0:
            self.notes.append(
                "frames: the file has no committed frame yet (a run that has "
                "just started, or was killed before its first snapshot)."
            )
        self.time = src.time[self.frames]
        self.step = src.step[self.frames]

        self._lock = threading.RLock()
        self._cache: OrderedDict[int, dict] = OrderedDict()
        self._cache_bytes = int(cache_bytes)
        self._cached = 0
        self.n_binned = 0  # frames binned so far (tests check each is binned once)
        self._budget_evicted: set[int] = set()  # frames dropped for lack of room
        # cached frames whose arrays are views of a block's (T, ...) arrays: frame -> block,
        # block -> its cached frames, and the blocks that lost a frame during this call
        self._block_of: dict[int, int] = {}
        self._block_frames: dict[int, set[int]] = {}
        # block -> its frames in order and the variables that can still be handed out
        # whole (see _lend)
        self._block_lendable: dict[int, tuple[list[int], dict[str, np.ndarray]]] = {}
        self._blocks_made = 0
        self._blocks_losing: set[int] = set()
        self._warned = False
        self._template = self._cached_template(source is None)
        #: memory of one frame's variables (moments and fields) in the cache [bytes]
        self.frame_bytes = int(
            sum(self._template.variables[v].nbytes for v in self._template.data_vars)
        )
        self._n_vars = len(self._template.data_vars)
        self._served: dict[int, set] = {}

    def _note_escaped(self, drum: bool) -> None:
        """Note (and, on a drum grid, warn about) beads of the last frame outside the grid.

        The binning drops them silently; beads outside a drum mean the run blew up. A run
        that recorded its count of beads outside the drum (observable
        ``beads_outside_drum``) is noted from that count over the frames opened.
        """
        if not len(self.frames):
            return
        if self._note_recorded_escapes(drum):
            return
        t = int(self.frames[-1])
        try:
            # H5MDSource.read reads one element without counting a frame read; a Universe's
            # adapter (readers._universe_source) has only read_frame
            read = getattr(self.source, "read", None)
            if read is not None:
                x = self._positions_read.get(t)
                if x is None:
                    x = self._positions_read[t] = read("position", t)
            else:
                x = self.source.read_frame(t, elements=("position",))["position"]
        except TrajectoryError:  # the frame itself says what is wrong when it is asked
            return
        g = self.grid
        out = ~(
            (x[:, 0] >= g.x_edges[0])
            & (x[:, 0] < g.x_edges[-1])
            & (x[:, 2] >= g.z_edges[0])
            & (x[:, 2] < g.z_edges[-1])
        )
        k = int(np.count_nonzero(out))
        if not k:
            return
        text = (
            f"beads outside the grid: {k} of {len(x)} beads of frame {t} lie outside the "
            "bin grid and are not counted in the fields"
        )
        self.notes.append(text + ".")
        if drum:
            warnings.warn(
                f"{self.path}: {text}; outside a drum, the run blew up (lower dt)",
                EscapedBeadsWarning,
                stacklevel=5,
            )

    def _note_froude(self) -> None:
        """Note a drum above Froude number 1: its bed cataracts or centrifuges."""
        p = self.parameters
        try:
            rpm, R = float(p["drum_rpm"]), float(p["drum_radius"])
            g = float(np.linalg.norm(np.asarray(p["gravity"], dtype=float)))
        except (KeyError, TypeError, ValueError):
            return
        if g > 0 and (rpm * 2.0 * math.pi / 60.0) ** 2 * R / g > 1.0:
            fr = (rpm * 2.0 * math.pi / 60.0) ** 2 * R / g
            self.notes.append(
                f"Froude number: omega^2 R / g = {fr:.3g} is above 1 ({rpm:g} rpm): the bed "
                "slips, cataracts or centrifuges; it has no flowing layer (the flow "
                "features refuse it; docs/stability.rst)."
            )

    def _note_recorded_escapes(self, drum: bool) -> bool:
        """Note the recorded count of beads outside the drum; whether it noted any."""
        series = getattr(self.source, "observables", {}).get(OUTSIDE_DRUM)
        if series is None:
            return False
        try:
            counts = np.asarray(series[: self.source.n_frames], dtype=np.float64)[self.frames]
        except (OSError, ValueError, TypeError, IndexError):
            return False
        bad = np.flatnonzero(~(counts == 0))  # NaN counts as bad
        if not bad.size:
            return False
        first = int(self.frames[bad[0]])
        worst = int(np.nanmax(counts)) if np.isfinite(counts).any() else -1
        text = (
            f"beads outside the drum: the run recorded up to {worst} of "
            f"{self.source.n_atoms} beads outside the drum ({bad.size} of {len(counts)} "
            f"frames, first frame {first}, /observables/{OUTSIDE_DRUM}); they lie outside "
            "the bin grid and are not counted in the fields"
        )
        self.notes.append(text + ".")
        warnings.warn(
            f"{self.path}: {text}; the run blew up (lower dt) or its scene drove beads "
            "through the wall",
            EscapedBeadsWarning,
            stacklevel=6,
        )
        return True

    def _period(self):
        src = self.source
        p = self.parameters.get("period")
        if p is not None:
            return _check_period(_positive("period", p, self.path, "m"), self, "/parameters")
        if src.boundary[1] == "periodic":
            edges = src.box(0)
            if edges is not None:
                ly = float(edges[1] if edges.ndim == 1 else edges[1, 1])
                self.notes.append(f"period: from the box, y edge {ly:g} m.")
                return _check_period(ly, self, "the box's y edge")
        return None

    def _frame0_extent(self):
        """(low, high) corners of the beads in frame 0, radii included [m]."""
        src = self.source
        if src.n_frames == 0:
            raise MissingParameterError(
                f"{self.path}: the file has no frame to take the grid extent from (no drum "
                "radius or period in /parameters). Fix: pass extent=((xmin, xmax), (zmin, "
                "zmax)) in m, or add drum_radius and period to /parameters."
            )
        pos = src.read_frame(0, elements=("position",))["position"]
        src.n_frame_reads -= 1  # geometry, not a field frame
        if getattr(src, "read", None) is not None:  # an H5MDSource (see _inputs)
            self._positions_read[0] = pos
        rmax = float(self.radius.max()) if self.radius is not None else self.bead_diameter / 2
        # column by column: numpy's axis-0 reduction of an (N, 3) array is ~18x slower
        lo = np.array([pos[:, k].min() for k in range(3)])
        hi = np.array([pos[:, k].max() for k in range(3)])
        return lo - rmax, hi + rmax

    def _grid(self, extent):
        b = self.bin_size * self.bead_diameter
        radius = self.parameters.get("drum_radius")
        corners = None
        length_y = self.period
        if length_y is None:
            corners = self._frame0_extent()
            length_y = float(corners[1][1] - corners[0][1])
            self.notes.append(
                f"length_y: no period, bins span the y extent of the beads in frame 0 "
                f"({length_y:g} m)."
            )
        if radius is not None and extent is None:
            radius = _positive("drum_radius", radius, self.path, "m")
            _check_grid_size(2 * radius, 2 * radius, b, self.path)
            return Grid.for_drum(radius, length_y, b)
        # no drum: bins over the given extent or the beads' extent in frame 0
        if extent is None:
            lo, hi = corners if corners is not None else self._frame0_extent()
            x_range, z_range = (lo[0], hi[0]), (lo[2], hi[2])
            self.notes.append(
                "grid: no drum in /parameters, so bins cover the extent of the beads in "
                "frame 0 (beads leaving it later are not counted; pass extent= to fix it)."
            )
        else:
            try:
                (x_range, z_range) = extent
                x_range, z_range = tuple(map(float, x_range)), tuple(map(float, z_range))
            except (TypeError, ValueError):
                raise ValueError(
                    f"{self.path}: extent={extent!r}; expected ((xmin, xmax), (zmin, zmax)) in m."
                ) from None
        _check_grid_size(x_range[1] - x_range[0], z_range[1] - z_range[0], b, self.path)
        return Grid.for_extent(x_range, z_range, length_y, b)

    def _moments(self, frame: int | None) -> dict:
        """Moments of one file frame (None: an empty frame, for the template)."""
        args, kw = self._inputs(frame)
        return frame_moments_start(*args, **kw).result()

    def _moments_block(self, frames: list[int]) -> list[dict]:
        """Moments of file frames, the HDF5 read of frame t+1 overlapping the binning of t.

        The (nogil) kernels of frame t run in the fields' pool threads while this thread
        reads frame t+1 (h5py holds the GIL through each dataset read, so the reads stay
        here). Each frame's kernels write only that frame's arrays: the moments are those
        of :meth:`_moments`, frame by frame. On the reference-size benchmark the block
        costs ~0.8 of the serial read-then-bin (docs/benchmarks/fields.rst).
        """
        # two sets of arrays to read the contacts into, in turn: frame t+1 is read into
        # the set of frame t-1, whose kernels have finished (result() below)
        make = getattr(self.source, "_contact_buffers", None)
        sets = [make(), make()] if make is not None and len(frames) > 2 else None
        moms, pending = [], None
        for k, frame in enumerate(frames):
            args, kw = self._inputs(frame, None if sets is None else sets[k % 2])
            if pending is not None:
                moms.append(pending.result())
            pending = frame_moments_start(*args, **kw)
        if pending is not None:
            moms.append(pending.result())
        return moms

    def _inputs(self, frame: int | None, buffers: dict | None = None):
        """frame_moments arguments of one file frame (None: an empty frame), the contacts
        read into ``buffers`` (an H5MDSource's ``_contact_buffers()``)."""
        src = self.source
        if frame is None:
            pos = np.empty((0, 3))
            vel = np.empty((0, 3)) if "velocity" in src.elements else None
            radius = np.empty(0) if self.radius is not None else None
            mass = np.empty(0)
            c = None
        else:
            # a position read at open is not read again (~0.6 ms on the reference frame):
            # the same values, and read_frame counts the frame read as before
            pos = self._positions_read.pop(frame, None)
            if pos is None:
                data = src.read_frame(frame)
                pos = data["position"]
            else:
                data = src.read_frame(frame, elements=("velocity",))
            vel = data.get("velocity")
            radius, mass = self.radius, self.mass
            c = (
                self._read_contacts(frame, buffers)
                if (src.has_contacts or src.has_wall_contacts)
                else None
            )
        kw = {}
        if src.has_contacts:
            kw.update(
                pairs=np.empty((0, 2), np.int64) if c is None else c.pairs,
                pair_force=np.empty((0, 3)) if c is None else c.force,
                pair_branch=np.empty((0, 3)) if c is None else c.branch,
            )
        if src.has_wall_contacts and self.wall_contacts:
            kw.update(
                wall_bead=np.empty(0, np.int64) if c is None else c.wall_bead,
                wall_force=np.empty((0, 3)) if c is None else c.wall_force,
                wall_branch=np.empty((0, 3)) if c is None else c.wall_branch,
            )
        kw["period"] = self.period
        # read_frame / read_contacts checked finiteness and the bead indices already
        kw["checked"] = frame is not None
        return (self.grid, pos, vel, radius, mass), kw

    def _read_contacts(self, frame: int, buffers: dict | None = None):
        """The source's contacts of ``frame``, the bead indices in the file's integer dtype
        where the source offers it (H5MDSource; a Universe's adapter gives int64):
        ``frame_moments`` takes any integer indices, with the same moments."""
        read = getattr(self.source, "_read_contacts", None)
        if read is None:
            return self.source.read_contacts(frame)
        return read(frame, widen=False, buffers=buffers)

    def attrs(self) -> dict:
        # The Dataset's attributes are the scene parameters (docs/dataset.rst), kept small
        # because every pooled, selected and stacked Dataset copies them: no scene JSON
        # (every bead's state; readers.scene reads it from the file) and no per-bead array
        # that a writer may have put in /parameters.
        a, left_out = {}, []
        for k, v in self.parameters.items():
            if np.size(v) > MAX_ATTR_VALUES:
                left_out.append(f"{k} ({np.size(v)} values)")
            else:
                a[k] = v
        a.update(
            source=self.path,
            particle_group=self.source.particle_group,
            bin_size=self.bin_size,
            bin_size_m=self.bin_size * self.bead_diameter,
            bead_diameter=self.bead_diameter,
            particle_density=self.particle_density,
            wall_contacts_in_stress=int(self.wall_contacts and self.source.has_wall_contacts),
        )
        notes = list(self.notes)
        if left_out:
            notes.append(
                f"/parameters {', '.join(left_out)}: arrays of over "
                f"{MAX_ATTR_VALUES} values, not copied to the attributes; read them "
                "with granflow.h5md.read_parameters(path)"
            )
        if notes:
            a["notes"] = "\n".join(notes)
        return a

    def _options(self) -> dict:
        return dict(
            bead_diameter=self.bead_diameter,
            particle_density=self.particle_density,
            method=self.method,
            min_count=self.min_count,
            kinetic_stress=self.kinetic_stress,
            shear_rate=self.shear_rate,
        )

    def _cached_template(self, cacheable: bool) -> xr.Dataset:
        """:meth:`_derive_template`, or the one of an earlier open of the unchanged file
        with the same options (the same notes and attributes: they come from the file's
        layout and the options). Never mutated: Datasets are built from copies of it."""
        key = self.registry_key() if cacheable else None
        attrs = repr(self.attrs())
        with _TEMPLATES_LOCK:
            hit = _TEMPLATES.get(key) if key is not None else None
            if hit is not None:
                _TEMPLATES.move_to_end(key)
        if hit is not None and hit[0] == attrs:
            return hit[1]
        tmpl = self._derive_template()
        if key is not None:
            with _TEMPLATES_LOCK:
                _TEMPLATES[key] = (attrs, tmpl)
                while len(_TEMPLATES) > _TEMPLATES_SIZE:
                    _TEMPLATES.popitem(last=False)
        return tmpl

    def _derive_template(self) -> xr.Dataset:
        """The Dataset of an empty frame: the variables, dims, dtypes and attributes."""
        ds = moments_to_dataset([self._moments(None)], self.grid, [0.0], [0], attrs=self.attrs())
        return derive(ds, **self._options())

    def _derive_frames(self, frames: list[int]) -> dict[str, np.ndarray]:
        """Every variable of the template for time positions ``frames``, (T, ...) each.

        Plain arrays (:func:`granflow.fields.derive_arrays`: the values of ``derive``, bit
        for bit), not a Dataset: building and taking apart two Datasets a block cost
        ~1.5 ms a frame on 55 x 40 bins, more than the raw read of a frame without
        contacts.
        """
        moms = self._moments_block([int(self.frames[t]) for t in frames])
        self.n_binned += len(frames)
        stacked = stack_moments(moms)
        fields = derive_arrays(stacked, self.grid.bin_volume, **self._options())
        values = {f"moment_{k}": v for k, v in stacked.items()}
        values.update(fields)
        return {v: values[v] for v in self._template.data_vars}

    @property
    def template(self) -> xr.Dataset:
        return self._template

    def _reopen_if_closed(self):
        if self.source.closed:  # closed by ds.close(): reopen on demand
            self._positions_read.clear()  # the file may have been replaced since
            self.source = H5MDSource(
                self.path,
                units=self._kwargs["units"],
                particle_group=self._kwargs["particle_group"],
            )

    def get(self, name: str, frames: np.ndarray) -> np.ndarray:
        """``name`` for positions ``frames`` of the time axis, shape (len(frames), ...).

        Missing frames are binned and derived in blocks of at most :data:`BLOCK_FRAMES`
        (bounded temporaries); every variable of a computed frame goes into the LRU
        cache, within ``cache_bytes``.

        A computed frame's cache entry views the block's arrays, not copies of them:
        copying every variable of every frame into the cache (and again out of it) cost
        ~0.8 ms a frame on 55 x 40 bins. A view pins its whole block, so a block that
        loses some of its frames (served in full, or evicted) while others stay cached
        has those others copied out of it at the end of the call (:meth:`_unpin`): the
        memory held stays that of the cached frames, as with copies. A request for the
        whole time axis when it is one block (``ds.load()`` of up to
        :data:`BLOCK_FRAMES` frames asks each variable so) is handed the block's array
        itself (:meth:`_lend`).
        """
        tmpl = self._template.variables[name]  # a Variable: no DataArray built per call
        with self._lock:
            self._reopen_if_closed()
            order = frames.tolist()
            try:
                lent = self._lend(order, name)
                if lent is not None:
                    return lent
                return self._get_copy(name, order, tmpl)
            finally:
                self._unpin()

    def _get_copy(self, name: str, order: list[int], tmpl: xr.Variable) -> np.ndarray:
        """:meth:`get` into a new array: the cached frames copied, the missing ones binned
        (and the block's own array handed out when the request is the whole time axis,
        binned as one block)."""
        pos_of: dict[int, list[int]] = {}
        for k, t in enumerate(order):
            pos_of.setdefault(t, []).append(k)
        # a cached frame whose array of `name` was handed out (_lend) is binned again:
        # the caller owns that array and may have written into it
        for t in [t for t in pos_of if t in self._cache and name not in self._cache[t]]:
            self._drop(t)
        missing = [t for t in pos_of if t not in self._cache]
        # the whole axis in one block, none of it cached: bin it, then hand it out
        whole = 0 < len(missing) == len(order) == len(self.frames) <= BLOCK_FRAMES
        out = None if whole else np.empty((len(order),) + tmpl.shape[1:], tmpl.dtype)
        # one position: an int index (a list index is numpy's slower fancy indexing)
        where = {t: (ks[0] if len(ks) == 1 else ks) for t, ks in pos_of.items()}
        for t in pos_of:
            if t in self._cache:
                out[where[t]] = self._cache[t][name]
                self._cache.move_to_end(t)
                self._served_from(t, name)
        for b in range(0, len(missing), BLOCK_FRAMES):
            block = missing[b : b + BLOCK_FRAMES]
            self._warn_if_binned_again(block, len(missing))
            values = self._derive_frames(block)
            key = self._blocks_made
            self._blocks_made += 1
            self._block_lendable[key] = (block, self._lendable(values))
            for k, t in enumerate(block):
                entry = {v: arr[k] for v, arr in values.items()}
                if not whole:
                    out[where[t]] = entry[name]
                self._cache[t] = entry
                self._block_of[t] = key
                self._block_frames.setdefault(key, set()).add(t)
                self._served[t] = set()
                self._cached += self.frame_bytes
                if not whole:
                    self._served_from(t, name)
            if whole:
                out = self._lend(order, name)
                if out is None:  # not lendable (an alias of another variable): a copy
                    out = np.empty((len(order),) + tmpl.shape[1:], tmpl.dtype)
                    for k, t in enumerate(order):
                        out[k] = self._cache[t][name]
                        self._served_from(t, name)
            # after the block's frames are in: evicting frame by frame as they went in
            # leaves the same frames (the newest that fit), and the request has its values
            self._evict()
        return out

    def _lendable(self, values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The variables of a block that :meth:`_lend` may hand out: writeable arrays of
        the template's dtype that share no memory with another variable (``bead_count``
        is ``moment_count``; the particle moments are columns of one record array, which
        they may share as long as no two of them overlap), and only views whose
        variables together span their base array: a file without velocities leaves most
        columns of the moment records unused, which views handed out would keep alive."""
        by_base: dict[int, tuple[np.ndarray, list[str]]] = {}
        for v, a in values.items():
            base = a
            while base.base is not None:
                base = base.base
            by_base.setdefault(id(base), (base, []))[1].append(v)
        tmpl = self._template.variables
        ok = {}
        for base, names in by_base.values():
            if sum(values[v].nbytes for v in names) < base.nbytes:
                continue
            for v in names:
                a = values[v]
                if not a.flags.writeable or a.dtype != tmpl[v].dtype:
                    continue
                if any(w != v and np.shares_memory(a, values[w]) for w in names):
                    continue
                ok[v] = a
        return ok

    def _lend(self, order: list[int], name: str) -> np.ndarray | None:
        """The block's own array of ``name`` when ``order`` is the whole time axis and
        exactly one block's frames, in the block's order, all cached: handed out instead
        of copied.

        ``ds.load()`` asks for every variable of all its frames; copying each out of the
        block's arrays into a new array cost ~1 ms a frame on 55 x 40 bins (page faults
        of the new memory, mostly). The array handed out leaves the frames' cache
        entries, so what the caller writes into it is never served again: asking for
        ``name`` of those frames later bins them again (:meth:`get`). Only the whole
        axis is lent: xarray keeps a variable fetched whole (its in-memory cache), so
        that variable is not asked for again, whereas a part (``isel``) is often
        followed by more of the same variable. None when the request is anything else
        (then :meth:`get` copies).
        """
        if not order or len(order) != len(self.frames):
            return None
        key = self._block_of.get(order[0])
        known = self._block_lendable.get(key)
        if known is None or known[0] != order or name not in known[1]:
            return None
        if any(name not in self._cache.get(t, ()) for t in order):
            return None
        arr = known[1].pop(name)
        for t in order:
            del self._cache[t][name]
            self._cache.move_to_end(t)
            self._served_from(t, name)
        return arr

    def _warn_if_binned_again(self, block: list[int], n_missing: int) -> None:
        again = [t for t in block if t in self._budget_evicted]
        if again and not self._warned:
            self._warned = True
            warnings.warn(
                f"{self.path}: frames are being binned again because the field "
                f"cache (cache_bytes = {self._cache_bytes / 2**20:.0f} MiB, "
                f"{self.frame_bytes / 2**20:.2f} MiB a frame) holds fewer frames "
                f"than were asked for ({n_missing}); loading variable by "
                "variable then bins every frame once per variable. Fix: open with "
                "chunks={'time': 10} (dask computes each frame once for all "
                "variables), or pass a larger cache_bytes.",
                FieldCacheWarning,
                stacklevel=7,
            )

    def _drop(self, t: int) -> None:
        """Take frame ``t`` out of the cache (its block, if it views one, loses it)."""
        del self._cache[t], self._served[t]
        self._cached -= self.frame_bytes
        key = self._block_of.pop(t, None)
        if key is not None:
            left = self._block_frames[key]
            left.discard(t)
            if left:
                self._blocks_losing.add(key)
            else:
                del self._block_frames[key]
                self._block_lendable.pop(key, None)
                self._blocks_losing.discard(key)

    def _unpin(self) -> None:
        """Copy the cached frames of blocks that lost frames out of those blocks, so
        that the block's arrays are freed (a view would keep all of them)."""
        for key in self._blocks_losing:
            self._block_lendable.pop(key, None)
            for t in self._block_frames.pop(key, ()):
                self._cache[t] = {v: a.copy() for v, a in self._cache[t].items()}
                del self._block_of[t]
        self._blocks_losing.clear()

    def _served_from(self, t: int, name: str):
        """Once every variable of a cached frame has been served, drop it: streaming
        frame after frame (``ds.isel(time=t).load()``) then holds one frame, not the
        whole budget."""
        served = self._served[t]
        served.add(name)
        if len(served) == self._n_vars:
            self._drop(t)

    def _evict(self):
        while self._cached > self._cache_bytes and self._cache:
            t = next(iter(self._cache))
            self._drop(t)
            self._budget_evicted.add(t)

    def block(self, frames) -> dict:
        """All variables of time positions ``frames`` as ``name -> (len(frames), ...)``.

        One binning for all variables: the unit of work of :func:`granflow.open`'s dask
        graph (each variable's chunk is a key of this block).
        """
        frames = np.asarray(frames, dtype=np.int64)
        with self._lock:
            self._reopen_if_closed()
            return self._derive_frames(frames.tolist())

    def clear_cache(self):
        with self._lock:
            self._cache.clear()
            self._served.clear()
            self._cached = 0
            self._budget_evicted.clear()
            self._block_of.clear()
            self._block_frames.clear()
            self._block_lendable.clear()
            self._blocks_losing.clear()

    # pickled by name and options, unpickled to one shared object per process
    def registry_key(self) -> tuple:
        try:
            mtime = os.stat(self.path).st_mtime_ns
        except OSError:
            mtime = 0
        return (self.path, mtime, repr(sorted(self._kwargs.items())))

    def __reduce__(self):
        return (_get_field_source, (self.registry_key(), self._kwargs))

    def close(self):
        self.source.close()


def open_field_source(path, **kwargs) -> FieldSource:
    """A new :class:`FieldSource`, registered so that its pickles unpickle to it."""
    fs = FieldSource(path, **kwargs)
    with _REGISTRY_LOCK:
        _REGISTRY.setdefault(fs.registry_key(), fs)
    return fs


class FieldArray(BackendArray):
    """One lazily computed variable of a granflow field Dataset."""

    def __init__(self, fs: FieldSource, name: str):
        self.fs = fs
        self.name = name
        tmpl = fs.template.variables[name]
        self.shape = (len(fs.frames),) + tmpl.shape[1:]
        self.dtype = tmpl.dtype

    def __getitem__(self, key):
        return indexing.explicit_indexing_adapter(
            key, self.shape, indexing.IndexingSupport.OUTER, self._raw_indexing_method
        )

    def _raw_indexing_method(self, key: tuple):
        tkey, rest = key[0], key[1:]
        positions = np.arange(self.shape[0])[tkey]
        scalar = isinstance(tkey, (int, np.integer))
        data = self.fs.get(self.name, np.atleast_1d(positions))
        # outer indexing of the other axes, one axis at a time
        axis = 1
        for k in rest:
            if not (isinstance(k, slice) and k == slice(None)):
                index = [slice(None)] * data.ndim
                index[axis] = k
                data = data[tuple(index)]
            if not isinstance(k, (int, np.integer)):  # an integer drops its axis
                axis += 1
        if scalar:
            data = data[0]
        return data


class GranflowBackendEntrypoint(BackendEntrypoint):
    """``xr.open_dataset(path, engine="granflow", bin_size=2.5, ...)``: lazy fields.

    Keywords are those of :func:`granflow.open` (bin_size in bead diameters,
    bead_diameter, particle_density, frames, method, min_count, kinetic_stress, shear_rate,
    units, particle_group,
    extent, wall_contacts, cache_bytes).
    """

    description = "Lazy continuum fields (granflow) from H5MD granular trajectories"
    url = "https://github.com/granflow/granflow"
    open_dataset_parameters = (
        "filename_or_obj",
        "drop_variables",
        "bin_size",
        "bead_diameter",
        "particle_density",
        "frames",
        "method",
        "min_count",
        "kinetic_stress",
        "shear_rate",
        "units",
        "particle_group",
        "extent",
        "wall_contacts",
        "cache_bytes",
    )

    def open_dataset(
        self,
        filename_or_obj,
        *,
        drop_variables=None,
        bin_size=2.5,
        bead_diameter=None,
        particle_density=None,
        frames=None,
        method="full",
        min_count=4,
        kinetic_stress="mean",
        shear_rate="in_plane",
        units=None,
        particle_group=None,
        extent=None,
        wall_contacts=True,
        cache_bytes=DEFAULT_CACHE_BYTES,
    ):
        if not isinstance(filename_or_obj, (str, os.PathLike)):
            raise TypeError(
                f"engine='granflow' opens a trajectory by path; received "
                f"{type(filename_or_obj).__name__}. Fix: pass the file name."
            )
        kwargs = dict(
            path=os.fspath(filename_or_obj),
            bin_size=bin_size,
            bead_diameter=bead_diameter,
            particle_density=particle_density,
            frames=frames.tolist() if isinstance(frames, np.ndarray) else frames,
            method=method,
            min_count=min_count,
            kinetic_stress=kinetic_stress,
            shear_rate=shear_rate,
            units=units,
            particle_group=particle_group,
            extent=extent,
            wall_contacts=wall_contacts,
            cache_bytes=cache_bytes,
        )
        fs = open_field_source(**kwargs)
        return dataset_from_source(fs, drop_variables=drop_variables)

    def guess_can_open(self, filename_or_obj) -> bool:
        try:
            path = os.fspath(filename_or_obj)
        except TypeError:
            return False
        if os.path.splitext(path)[1].lower() not in (".h5", ".h5md", ".hdf5", ".hdf"):
            return False
        return is_h5md(path)


def _dask_variables(fs: FieldSource, names, time_chunk: int) -> dict:
    """Dask arrays sharing one task per time chunk: a frame is binned once for all."""
    import dask.array as da
    from dask.base import tokenize
    from dask.highlevelgraph import HighLevelGraph

    n = len(fs.frames)
    if n == 0:
        return {
            name: da.from_array(
                np.empty(
                    (0,) + fs.template.variables[name].shape[1:], fs.template.variables[name].dtype
                )
            )
            for name in names
        }
    bounds = list(range(0, n, time_chunk)) + [n]
    chunks_t = tuple(b - a for a, b in zip(bounds[:-1], bounds[1:]))
    token = tokenize(fs.registry_key(), time_chunk)
    block_name = f"granflow-frames-{token}"
    block_layer = {
        (block_name, c): (FieldSource.block, fs, list(range(a, b)))
        for c, (a, b) in enumerate(zip(bounds[:-1], bounds[1:]))
    }
    out = {}
    for name in names:
        tmpl = fs.template.variables[name]
        tail = tmpl.shape[1:]
        vname = f"granflow-{name}-{token}"
        layer = {
            (vname, c) + (0,) * len(tail): (operator.getitem, (block_name, c), name)
            for c in range(len(chunks_t))
        }
        graph = HighLevelGraph(
            {block_name: block_layer, vname: layer}, {block_name: set(), vname: {block_name}}
        )
        out[name] = da.Array(
            graph, vname, chunks=(chunks_t,) + tuple((s,) for s in tail), dtype=tmpl.dtype
        )
    return out


def dataset_from_source(
    fs: FieldSource, drop_variables=None, time_chunk: int | None = None
) -> xr.Dataset:
    """The lazy Dataset of a :class:`FieldSource`.

    ``time_chunk=None``: lazily indexed numpy-backed variables (frames computed on
    demand, shared through the frame cache). An int: dask arrays with that many frames
    per chunk, all variables of a chunk computed by one task.
    """
    tmpl = fs.template
    drop = set(drop_variables or ())
    names = [n for n in tmpl.data_vars if n not in drop]
    dask_vars = _dask_variables(fs, names, time_chunk) if time_chunk is not None else {}
    data_vars = {}
    for name in names:
        var = tmpl.variables[name]
        if time_chunk is None:
            arr = indexing.LazilyIndexedArray(FieldArray(fs, name))
        else:
            arr = dask_vars[name]
        v = xr.Variable(var.dims, arr, attrs=dict(var.attrs))
        v.encoding["preferred_chunks"] = {"time": 1}
        data_vars[name] = v
    coords = {}
    for name in tmpl.coords:
        c = tmpl.variables[name]
        if "time" in c.dims:
            continue
        coords[name] = c.copy()
    coords["time"] = xr.Variable("time", fs.time, attrs=dict(tmpl.variables["time"].attrs))
    coords["step"] = xr.Variable("time", fs.step, attrs=dict(tmpl.variables["step"].attrs))
    coords["frame"] = xr.Variable(
        "time",
        fs.frames.astype(np.int64),
        attrs={"units": "1", "long_name": "frame index in the file"},
    )
    ds = xr.Dataset(data_vars, coords=coords, attrs=dict(tmpl.attrs))
    ds.set_close(fs.close)
    return ds
