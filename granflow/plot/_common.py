"""Helpers shared by the plots: pyplot on first use, a new Axes, bin edges from centres."""

from __future__ import annotations

import numpy as np

__all__ = ["pyplot", "axes", "edges"]


def pyplot():
    """``matplotlib.pyplot``, imported when something is drawn (not with granflow.plot)."""
    import matplotlib.pyplot as plt

    return plt


def axes(ax=None, **subplots):
    """``ax``, or the Axes of a new figure made with ``plt.subplots(**subplots)``."""
    if ax is None:
        _, ax = pyplot().subplots(**subplots)
    return ax


def edges(centres: np.ndarray) -> np.ndarray:
    """Cell edges of a 1-D grid from its cell centres (midpoints, ends mirrored).

    A single centre gets a cell of width 1 around it.
    """
    c = np.asarray(centres, dtype=float)
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])
