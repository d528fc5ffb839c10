"""What the figures of a report need: the opened run or sweep, its series and parameters.

:func:`open_source` opens any report source (a run file, several, a sweep folder, or a
Dataset) and chooses the first frame to analyse; :class:`Context` pools the snapshots
into windows once and keeps every shared analysis (surfaces, slices) with its failure, so
that each figure that needs a failed analysis says why instead of computing it again;
:func:`page_info` is the parameters table of the page.

The sweep is opened through :func:`granflow.readers.open_sweep`: a report reads sweeps
but does not depend on :mod:`granflow.sweep`, which runs them.
"""

from __future__ import annotations

import os
import pathlib
from collections.abc import Callable
from typing import Any

import numpy as np
import xarray as xr

__all__ = ["AnalysisError", "Context", "open_source", "page_info"]


class AnalysisError(RuntimeError):
    """An analysis a figure needs failed earlier; the message says why."""


class Context:
    """The opened data, with each shared analysis computed once (or its failure kept)."""

    def __init__(self, ds: xr.Dataset, observables: list[tuple[Any, xr.Dataset]], window: int):
        self.raw = ds
        self.observables = observables
        self.window = window
        self.sweep = "rpm" in ds.dims
        self._cache: dict[str, Any] = {}

    def cached(self, key: str, compute: Callable[[], Any]) -> Any:
        """``compute()`` once per ``key``; a failure is kept and raised as AnalysisError."""
        if key not in self._cache:
            try:
                self._cache[key] = (True, compute())
            except Exception as exc:  # noqa: BLE001 - kept, reported by each figure
                self._cache[key] = (False, f"{type(exc).__name__}: {exc}")
        ok, value = self._cache[key]
        if not ok:
            raise AnalysisError(value)
        return value

    @property
    def pooled(self) -> xr.Dataset:
        """Windows of ``window`` snapshots pooled exactly (moments summed, fields re-derived)."""
        return self.cached("pooled", self._pool)

    def _pool(self) -> xr.Dataset:
        ds = self.raw
        has_moments = any(str(v).startswith("moment_") for v in ds.data_vars)
        n = ds.sizes.get("time", 1)
        if not has_moments or n < 2 or self.window <= 1:
            return ds.load()
        from granflow import fields

        # pooled windows are small (windows x bins): load once, every figure reuses them
        return fields.pool(ds, time=min(self.window, n)).load()

    def runs(self) -> list[tuple[Any, xr.Dataset]]:
        """(rpm or None, pooled Dataset of that run) for each run."""
        p = self.pooled
        if not self.sweep:
            return [(p.attrs.get("drum_rpm"), p)]
        return [(float(r), p.sel(rpm=r)) for r in p["rpm"].values]


def _series(path) -> xr.Dataset:
    """Head, shoulder and centre-of-mass series of a run (granflow.features.settling)."""
    from granflow import features

    series = features.settling(path)
    try:
        from granflow.h5md import read_parameters

        series.attrs.setdefault("drum_rpm", float(read_parameters(path)["drum_rpm"]))
    except Exception:  # noqa: BLE001 - the speed only labels the panel
        pass
    return series


def _steady_frame(series: xr.Dataset) -> tuple[int, str]:
    """First steady frame by features.steady_state, and a line saying how it was chosen."""
    from granflow import features

    try:
        st = features.steady_state(series)
    except Exception as exc:  # noqa: BLE001 - analyse every frame, and say why
        return 0, f"all frames (no steady state detected: {exc})"
    first = int(st["first_frame"])
    return first, f"from frame {first} (t = {float(st['first_time']):.4g} s, steady_state)"


def _paths(source) -> list[pathlib.Path] | None:
    """The run files of a path, folder or sequence source (None for a Dataset)."""
    if isinstance(source, xr.Dataset):
        return None
    if isinstance(source, (str, os.PathLike)):
        p = pathlib.Path(source)
        if p.is_dir():
            from granflow.readers import sweep_paths

            return sweep_paths(p)
        if not p.is_file():
            raise FileNotFoundError(
                f"{p}: no such run file; expected an H5MD file written by granflow.simulate "
                "(granflow simulate ... -o run.h5) or a sweep folder"
            )
        return [p]
    return [pathlib.Path(q) for q in source]


def open_source(source, *, bin_size: float, first_frame, chunks=None):
    """(Dataset, [(rpm, series)], how the frames were chosen) for any report source."""
    paths = _paths(source)
    if paths is None:
        ds = source
        first = 0 if first_frame in (None, "auto") else int(first_frame)
        if first:
            ds = ds.isel(time=slice(first, None))
        return ds, [], ("all frames" if not first else f"from frame {first}")
    obs = []
    for p in paths:
        try:
            series = _series(p)
            obs.append((series.attrs.get("drum_rpm"), series))
        except Exception:  # noqa: BLE001 - the settling figure says it is missing
            obs.append((None, None))
    if first_frame == "auto":
        chosen = [_steady_frame(o) for _, o in obs if o is not None]
        first = max((c[0] for c in chosen), default=0)
        how = (
            "; ".join(c[1] for c in chosen)
            if len(chosen) == 1
            else (f"from frame {first} (latest steady frame over the runs)")
        )
    else:
        first = int(first_frame or 0)
        how = f"from frame {first}" if first else "all frames"
    obs = [(r, o) for r, o in obs if o is not None]
    frames = slice(first, None) if first else None
    if len(paths) == 1:
        import granflow

        ds = granflow.open(paths[0], bin_size=bin_size, frames=frames, chunks=chunks)
    else:
        from granflow.readers import open_sweep

        ds = open_sweep(paths, bin_size=bin_size, first_frame=first or None, chunks=chunks)
    return ds, obs, how


def page_info(ds: xr.Dataset, window: int, frames_how: str) -> dict[str, str]:
    """The parameters table of the page: drum, beads, snapshots, frames and pooling."""
    info = {}
    a = ds.attrs
    if "rpm" in ds.dims:
        info["speeds"] = ", ".join(f"{float(r):g}" for r in ds["rpm"].values) + " rpm"
    elif "drum_rpm" in a:
        info["drum speed"] = f"{float(a['drum_rpm']):g} rpm"
    if "drum_radius" in a:
        info["drum diameter"] = f"{2 * float(a['drum_radius']) * 1e3:g} mm"
    if "bead_diameter" in a:
        info["bead diameter"] = f"{float(a['bead_diameter']) * 1e3:g} mm"
    if "period" in a:
        info["axial period"] = f"{float(a['period']) * 1e3:g} mm"
    if "time" in ds.dims:
        t = ds["time"].values
        info["snapshots"] = (
            f"{ds.sizes['time']} ({float(np.min(t)):.4g} s – {float(np.max(t)):.4g} s)"
        )
    info["frames analysed"] = frames_how
    if any(str(v).startswith("moment_") for v in ds.data_vars):
        info["pooling"] = f"windows of {window} snapshots (moments summed exactly)"
    else:
        info["pooling"] = "none: the Dataset has no moment_* variables, fields as given"
    if "fields_kinetic_stress" in a or "fields_shear_rate" in a:
        # the two definitions derive() lets one choose (docs/dataset.rst), stated on the page
        about = (
            "velocity regression"
            if a.get("fields_kinetic_stress") == "regression"
            else "mean velocity"
        )
        block = "full tensor" if a.get("fields_shear_rate") == "full" else "in-plane (x, z) block"
        info["field definitions"] = (
            f"kinetic stress about the bin's {about}; shear rate and I from the {block} of D"
        )
    if "x" in ds.dims and len(ds["x"]) > 1:
        info["bin size"] = f"{float(ds['x'][1] - ds['x'][0]) * 1e3:.3g} mm"
    if a.get("notes"):
        info["notes"] = str(a["notes"])
    import granflow

    info["granflow"] = granflow.__version__
    return info
