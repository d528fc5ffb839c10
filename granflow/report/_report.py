"""``granflow.report.report``: open the source, draw the figures, write the page."""

from __future__ import annotations

import os
import pathlib
from collections.abc import Sequence

import xarray as xr

from ._context import Context, open_source, page_info
from ._figures import FIGURES, draw_figures
from ._html import Report, ReportWriteError, make_folder, remove_written, write_page

__all__ = ["report"]


def report(
    source: str | os.PathLike | Sequence[str | os.PathLike] | xr.Dataset,
    out_dir: str | os.PathLike | None = None,
    *,
    bin_size: float = 2.5,
    window: int = 10,
    first_frame: int | str | None = "auto",
    observables: xr.Dataset | None = None,
    title: str | None = None,
    dpi: int = 100,
    only: Sequence[str] | None = None,
    progress: bool = False,
) -> Report:
    """Write the reference's figure set of a run or a sweep as PNGs and an ``index.html``.

    Parameters
    ----------
    source : path, sequence of paths, folder or xarray.Dataset
        A run file written by :func:`granflow.simulate`; several run files or a folder of
        them (a sweep, opened with :func:`granflow.open_sweep`, figures in panels per
        speed); or a Dataset of the contract (with an ``rpm`` dim for a sweep).
    out_dir : path, optional
        Folder for the PNGs and ``index.html``; default ``<run>_report`` beside the run file
        (``report`` in the working directory for a Dataset).
    bin_size : float
        Bin edge in bead diameters (the reference: 2.5).
    window : int
        Snapshots pooled exactly into each window before fields are derived (the
        reference: 10). The maps show the mean over windows; μ(I) and φ(I) one point
        per bin, its mean over the windows, as the laws are fitted.
    first_frame : int, "auto" or None
        First snapshot to analyse. ``"auto"`` (default): the first steady frame that
        :func:`granflow.features.steady_state` proposes from the run's head, shoulder and
        centre-of-mass series (all frames, with a line on the page saying why, when it
        finds none); None or 0: every frame.
    observables : xarray.Dataset, optional
        Settling series for a Dataset ``source`` (see :func:`granflow.plot.read_observables`).
    title : str, optional
        Page title.
    dpi : int
        Resolution of the PNGs.
    only : sequence of str, optional
        Draw only these figures (names of :data:`FIGURES`).
    progress : bool
        Print one line per figure.

    Returns
    -------
    Report
        ``index`` (the path of ``index.html``) and one :class:`Figure` per figure: its PNG
        path, or the note that replaced it. ``report.json`` beside the page holds the
        same entries (and the fitted numbers) as data.

    Raises
    ------
    FileNotFoundError
        When the run file or sweep folder does not exist.
    ValueError
        For a non-positive ``window`` or an unknown name in ``only``.
    granflow.errors.MissingDataError
        When no frame is left to analyse (an empty run, or ``first_frame`` past its end).
    OSError
        When the folder refuses a write; what was written is removed again.

    Examples
    --------
    >>> rep = report("run.h5", "run_report")  # doctest: +SKIP
    >>> rep.index                             # doctest: +SKIP
    PosixPath('run_report/index.html')
    """
    if window < 1:
        raise ValueError(f"window must be a positive number of snapshots, got {window}")
    unknown = sorted(set(only or ()) - set(FIGURES))
    if unknown:
        raise ValueError(f"unknown figure name(s) {unknown}; expected some of {list(FIGURES)}")
    if out_dir is None:
        if isinstance(source, (str, os.PathLike)) and pathlib.Path(source).is_file():
            p = pathlib.Path(source)
            out_dir = p.with_name(p.stem + "_report")
        elif isinstance(source, (str, os.PathLike)):
            out_dir = pathlib.Path(source) / "report"
        else:
            out_dir = pathlib.Path("report")
    out_dir = pathlib.Path(out_dir)
    # the source is opened (and refused) before the folder exists: no empty folder left
    ds, obs, frames_how = open_source(source, bin_size=bin_size, first_frame=first_frame)
    if observables is not None:
        obs = [(observables.attrs.get("drum_rpm"), observables)]
    if ds.sizes.get("time", 0) == 0:
        from granflow.errors import MissingDataError

        raise MissingDataError(
            f"{source}: no frame to report on ({frames_how}); the run has written no "
            "snapshot yet, or first_frame is past the last one. Fix: let the run write "
            "frames, or pass first_frame=0"
        )
    if title is None:
        title = "granflow report"
        if isinstance(source, (str, os.PathLike)):
            title += f": {pathlib.Path(source).name}"
    created = make_folder(out_dir)
    try:
        figures = draw_figures(
            Context(ds, obs, window), out_dir, only=only, dpi=dpi, progress=progress
        )
        return write_page(out_dir, title, page_info(ds, window, frames_how), figures)
    except OSError as exc:  # a read-only or full folder: leave nothing half-written
        remove_written(out_dir, created)
        raise ReportWriteError(
            f"{out_dir}: cannot write the report ({exc.strerror or exc}); nothing was left "
            "there. Fix: choose another folder with -o, or free space"
        ) from None
