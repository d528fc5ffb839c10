"""The (x, z) bin grid of the homogenization.

Bins are rectangles in the plane of rotation (x, z) that span the whole periodic length
along the drum axis y, so each bin is an infinite (periodic) rectangular prism
``[x_lo, x_hi] x [0, length_y) x [z_lo, z_hi]`` and its volume is ``dx * dz * length_y``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["Grid"]


def _edges(name: str, edges: Any) -> np.ndarray:
    arr = np.asarray(edges, dtype=np.float64)
    if arr.ndim != 1 or arr.size < 2:
        raise ValueError(
            f"Grid: {name} must be a 1-D array of at least 2 bin edges (m); received shape "
            f"{arr.shape}. Pass e.g. np.linspace(-0.2, 0.2, 41)."
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"Grid: {name} contains NaN or infinite values; edges must be finite (m).")
    if not np.all(np.diff(arr) > 0):
        raise ValueError(
            f"Grid: {name} must be strictly increasing; received {arr[:6]}... "
            "Sort the edges and remove duplicates."
        )
    return np.ascontiguousarray(arr)


class Grid:
    """A rectangular (x, z) bin grid whose bins span the periodic length along y.

    Parameters
    ----------
    x_edges, z_edges : array_like
        Strictly increasing bin edges along x and z (m); ``nx = len(x_edges) - 1`` bins.
    length_y : float
        Extent of every bin along the drum axis y (m): the periodic length of the scene.
    drum_radius : float, optional
        Radius of the drum (m). With it, :attr:`inside` marks the bins entirely inside the
        drum; without it every bin is inside.
    centre : (float, float)
        (x, z) of the drum axis (m).
    y_centre : float
        Reference y (m) that particle y coordinates are taken relative to (for precision
        of the regression sums); with a period, ``y - y_centre`` is wrapped into
        ``[-period/2, period/2)``.

    Examples
    --------
    >>> g = Grid.for_drum(0.225, 0.024, 0.0075)
    >>> g.shape, round(float(g.bin_volume[0, 0]) * 1e6, 3)
    ((60, 60), 1.35)
    """

    def __init__(
        self,
        x_edges: Any,
        z_edges: Any,
        length_y: float,
        *,
        drum_radius: float | None = None,
        centre: tuple[float, float] = (0.0, 0.0),
        y_centre: float = 0.0,
    ) -> None:
        self.x_edges = _edges("x_edges", x_edges)
        self.z_edges = _edges("z_edges", z_edges)
        length_y = float(length_y)
        if not (math.isfinite(length_y) and length_y > 0):
            raise ValueError(
                f"Grid: length_y must be a positive finite length (m), the periodic length "
                f"the bins span; received {length_y!r}."
            )
        self.length_y = length_y
        if drum_radius is not None:
            drum_radius = float(drum_radius)
            if not (math.isfinite(drum_radius) and drum_radius > 0):
                raise ValueError(
                    f"Grid: drum_radius must be a positive finite length (m); received "
                    f"{drum_radius!r}. Pass drum_radius=None for a grid without a drum."
                )
        self.drum_radius = drum_radius
        self.centre = (float(centre[0]), float(centre[1]))
        self.y_centre = float(y_centre)
        for arr in (self.x_edges, self.z_edges):
            arr.flags.writeable = False

    # ------------------------------------------------------------------ constructors
    @classmethod
    def for_drum(
        cls,
        drum_radius: float,
        period: float,
        bin_size: float | tuple[float, float],
        centre: tuple[float, float] = (0.0, 0.0),
    ) -> Grid:
        """Square bins of ``bin_size`` (m) covering a drum of ``drum_radius`` (m).

        The grid is symmetric about the drum centre; the number of bins per axis is
        ``ceil(2 R / bin_size)``, so the outer bins may stick out of the drum (they are
        masked by :attr:`inside`). ``bin_size`` may be a pair ``(dx, dz)``.
        """
        if period is None or not (math.isfinite(float(period)) and float(period) > 0):
            raise ValueError(
                f"Grid.for_drum: period must be the positive periodic length of the drum "
                f"(m) that bins span; received {period!r}. For a scene without a period "
                "use Grid(x_edges, z_edges, length_y) with the axial extent of the beads."
            )
        drum_radius = float(drum_radius)
        if not (math.isfinite(drum_radius) and drum_radius > 0):
            raise ValueError(
                f"Grid.for_drum: drum_radius must be a positive finite length (m); "
                f"received {drum_radius!r}."
            )
        bx, bz = (bin_size, bin_size) if np.ndim(bin_size) == 0 else bin_size
        edges = []
        for b, c in ((float(bx), centre[0]), (float(bz), centre[1])):
            if not (math.isfinite(b) and b > 0):
                raise ValueError(
                    f"Grid.for_drum: bin_size must be a positive length (m); received "
                    f"{bin_size!r}. (granflow.open takes bin_size in bead diameters.)"
                )
            n = max(1, math.ceil(2.0 * drum_radius / b - 1e-9))
            edges.append(c + b * (np.arange(n + 1) - 0.5 * n))
        return cls(edges[0], edges[1], period, drum_radius=drum_radius, centre=centre)

    @classmethod
    def for_extent(
        cls,
        x_range: tuple[float, float],
        z_range: tuple[float, float],
        length_y: float,
        bin_size: float,
    ) -> Grid:
        """Square bins of ``bin_size`` (m) starting at the low corner and covering the
        ranges ``x_range`` and ``z_range`` (m) (e.g. the extent of the beads); no drum."""
        b = float(bin_size)
        if not (math.isfinite(b) and b > 0):
            raise ValueError(
                f"Grid.for_extent: bin_size must be a positive length (m); received {bin_size!r}."
            )
        edges = []
        for name, (lo, hi) in (("x_range", x_range), ("z_range", z_range)):
            lo, hi = float(lo), float(hi)
            if not (math.isfinite(lo) and math.isfinite(hi) and hi >= lo):
                raise ValueError(
                    f"Grid.for_extent: {name} must be finite (low, high) with high >= low; received {(lo, hi)!r}."
                )
            n = max(1, math.ceil((hi - lo) / b * (1 + 1e-12)))
            if lo + n * b <= hi:  # a point at the high end must fall inside the last bin
                n += 1
            edges.append(lo + b * np.arange(n + 1))
        return cls(edges[0], edges[1], length_y)

    @classmethod
    def from_dataset(cls, ds: Any) -> Grid:
        """The grid a Dataset of :func:`moments_to_dataset` was binned on (from its attrs)."""
        try:
            a = ds.attrs
            radius = a.get("grid_drum_radius")
            return cls(
                a["grid_x_edges"],
                a["grid_z_edges"],
                a["grid_length_y"],
                drum_radius=None if radius is None or not np.isfinite(radius) else radius,
                centre=tuple(a.get("grid_centre", (0.0, 0.0))),
                y_centre=a.get("grid_y_centre", 0.0),
            )
        except KeyError as err:
            raise ValueError(
                f"Grid.from_dataset: the Dataset lacks the attribute {err.args[0]!r}; it was "
                "not made by granflow.fields.moments_to_dataset (or its attrs were dropped)."
            ) from None

    # ------------------------------------------------------------------ geometry
    @property
    def nx(self) -> int:
        return self.x_edges.size - 1

    @property
    def nz(self) -> int:
        return self.z_edges.size - 1

    @property
    def shape(self) -> tuple[int, int]:
        """``(nx, nz)``."""
        return (self.nx, self.nz)

    @property
    def x(self) -> np.ndarray:
        """Bin centres along x (m), shape (nx,)."""
        return 0.5 * (self.x_edges[1:] + self.x_edges[:-1])

    @property
    def z(self) -> np.ndarray:
        """Bin centres along z (m), shape (nz,)."""
        return 0.5 * (self.z_edges[1:] + self.z_edges[:-1])

    @property
    def dx(self) -> np.ndarray:
        """Bin widths along x (m), shape (nx,)."""
        return np.diff(self.x_edges)

    @property
    def dz(self) -> np.ndarray:
        """Bin widths along z (m), shape (nz,)."""
        return np.diff(self.z_edges)

    @property
    def bin_volume(self) -> np.ndarray:
        """Volume of each bin (m3), shape (nx, nz): ``dx * dz * length_y``."""
        return self.dx[:, None] * self.dz[None, :] * self.length_y

    @property
    def inside(self) -> np.ndarray:
        """(nx, nz) bool: the bin lies entirely inside the drum (all True without a drum).

        A rectangle lies inside a disc iff its four corners do (the disc is convex).
        """
        if self.drum_radius is None:
            return np.ones(self.shape, dtype=bool)
        cx, cz = self.centre
        fx = np.maximum(np.abs(self.x_edges[:-1] - cx), np.abs(self.x_edges[1:] - cx))
        fz = np.maximum(np.abs(self.z_edges[:-1] - cz), np.abs(self.z_edges[1:] - cz))
        return fx[:, None] ** 2 + fz[None, :] ** 2 <= self.drum_radius**2

    def attrs(self) -> dict[str, Any]:
        """The grid as Dataset attributes (netCDF-friendly), read by :meth:`from_dataset`."""
        return {
            "grid_x_edges": self.x_edges.copy(),
            "grid_z_edges": self.z_edges.copy(),
            "grid_length_y": self.length_y,
            "grid_drum_radius": np.nan if self.drum_radius is None else self.drum_radius,
            "grid_centre": np.asarray(self.centre),
            "grid_y_centre": self.y_centre,
        }

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Grid):
            return NotImplemented
        return (
            np.array_equal(self.x_edges, other.x_edges)
            and np.array_equal(self.z_edges, other.z_edges)
            and self.length_y == other.length_y
            and self.drum_radius == other.drum_radius
            and self.centre == other.centre
            and self.y_centre == other.y_centre
        )

    def __repr__(self) -> str:
        drum = "" if self.drum_radius is None else f", drum_radius={self.drum_radius:g}"
        return (
            f"Grid({self.nx} x {self.nz} bins, x [{self.x_edges[0]:g}, {self.x_edges[-1]:g}] m, "
            f"z [{self.z_edges[0]:g}, {self.z_edges[-1]:g}] m, length_y={self.length_y:g} m{drum})"
        )
