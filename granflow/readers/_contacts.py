"""Per-frame contact lists (granflow's ``/contacts`` module, docs/h5md.rst)."""

from __future__ import annotations

import os

import MDAnalysis as mda

from granflow.errors import MissingDataError
from granflow.h5md import Contacts, H5MDSource

from ._mdanalysis import GranflowReader

__all__ = ["contacts", "Contacts"]


def contacts(universe_or_path, frame: int | None = None) -> Contacts:
    """The bead-bead and bead-wall contacts of one frame, in SI units.

    Parameters
    ----------
    universe_or_path : MDAnalysis.Universe, granflow.h5md.H5MDSource or str
        A Universe from :func:`granflow.readers.universe`, or the H5MD file.
    frame : int, optional
        Frame index (negative counts from the end). Default: the Universe's current
        frame; required with a path.

    Returns
    -------
    Contacts
        ``pairs`` (M, 2), ``force`` (M, 3) [N] on alpha by beta, ``branch`` (M, 3) [m]
        ``x_alpha - x_beta``; ``wall_bead``, ``wall``, ``wall_force``, ``wall_branch``
        for the bead-wall contacts. Reading it does not move the Universe's frame.

    Raises
    ------
    MissingDataError
        When the file has no ``/contacts`` group (e.g. files not written by granflow).

    Examples
    --------
    >>> c = granflow.readers.contacts("run.h5", -1)          # doctest: +SKIP
    >>> c.pairs.shape, c.force.sum(axis=0)                    # doctest: +SKIP
    """
    if isinstance(universe_or_path, mda.Universe):
        reader = universe_or_path.trajectory
        if not isinstance(reader, GranflowReader):
            raise TypeError(
                f"contacts() needs a Universe opened by granflow.readers.universe; this "
                f"one's trajectory reader is {type(reader).__name__}. Fix: open it with "
                "granflow.readers.universe(path)."
            )
        return _checked(reader.source, reader.frame if frame is None else frame)
    if frame is None:
        raise TypeError(
            "contacts(path, frame): give the frame index when reading from a file (only a "
            "Universe has a current frame)."
        )
    if isinstance(universe_or_path, H5MDSource):
        return _checked(universe_or_path, frame)
    with H5MDSource(os.fspath(universe_or_path)) as src:
        return _checked(src, frame)


def _checked(src: H5MDSource, frame: int) -> Contacts:
    if not (src.has_contacts or src.has_wall_contacts):
        raise MissingDataError(
            f"{src.filename}: no /contacts/bead_bead or /contacts/bead_wall group; this "
            "file carries no contact lists (only granflow's writer stores them). Fix: "
            "simulate with granflow, or use fields that need no contacts."
        )
    return src.read_contacts(frame)
