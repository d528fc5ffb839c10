"""A streaming parser of LAMMPS text dumps (``dump custom`` and ``dump local``, plain or gz).

A dump is a sequence of frames, each a header and a block of numbers::

    ITEM: TIMESTEP
    2000
    ITEM: NUMBER OF ATOMS            (dump local: NUMBER OF ENTRIES)
    174
    ITEM: BOX BOUNDS ff pp ff        (two letters per axis; pp = periodic)
    -0.018 0.018
    0 0.012
    -0.018 0.018
    ITEM: ATOMS id radius x y z ...  (dump local: ENTRIES c_pid[1] ...)
    <N lines of numbers>

:func:`iter_frames` yields one :class:`DumpFrame` at a time, so memory is one frame
whatever the file's length. The block of N lines is read with one ``islice`` and parsed
by pandas' C tokenizer (NumPy's ``fromstring`` for rows padded with several spaces):
see :func:`_parse_block` and ``benchmarks/bench_convert.py``. Every value is parsed as float64, so ids are exact up
to 2**53.

A frame cut short by the end of the file (a run killed while dumping) is not yielded:
the generator stops, and :attr:`DumpReader.truncated` says where. A malformed frame
anywhere else is a :class:`DumpError` that names the file, the frame, the line and the fix.
"""

from __future__ import annotations

import gzip
import io
import itertools
import os
import warnings
from collections.abc import Iterator
from typing import NamedTuple

import numpy as np
import pandas as pd

from granflow.errors import MissingDataError, TrajectoryError

__all__ = ["DumpError", "DumpFrame", "DumpReader", "open_dump"]


class DumpError(TrajectoryError):
    """A LAMMPS or LIGGGHTS dump file is malformed or disagrees with the other inputs."""


class DumpFrame(NamedTuple):
    """One frame of a dump, in the dump's own units."""

    #: the ``ITEM: TIMESTEP`` value
    step: int
    #: index of the frame in its file (0 = first)
    index: int
    #: line number (1-based) of the frame's ``ITEM: TIMESTEP``
    line: int
    #: (3, 2) low and high bounds of x, y, z
    box: np.ndarray
    #: (3,) bool, axis periodic (``pp``)
    periodic: np.ndarray
    #: column names, in the file's order
    columns: tuple[str, ...]
    #: (N, len(columns)) float64
    data: np.ndarray

    def column(self, name: str) -> int:
        """Index of column ``name`` (raises ``ValueError`` when absent)."""
        return self.columns.index(name)


def open_dump(path) -> tuple[io.BufferedReader, io.BufferedReader]:
    """(reader, raw file) of ``path``: the reader gunzips on the fly when it ends in ``.gz``."""
    path = os.fspath(path)
    raw = open(path, "rb")
    if path.endswith(".gz"):
        return io.BufferedReader(gzip.GzipFile(fileobj=raw, mode="rb"), buffer_size=1 << 20), raw
    return raw, raw


class DumpReader:
    """Iterate over the frames of one dump file, one frame in memory.

    Parameters
    ----------
    path : str or path-like
        A ``dump custom`` / ``dump local`` text file, optionally ``.gz``.
    item : {"ATOMS", "ENTRIES"}
        The block the frames must carry: per-atom (``dump custom``) or local
        (``dump local``).

    Attributes
    ----------
    truncated : str or None
        After iteration: a sentence saying which trailing frame was cut off and dropped.
    bytes_read : int
        Bytes of the file consumed so far (compressed bytes for ``.gz``): for progress.
    """

    def __init__(self, path, item: str) -> None:
        self.path = os.fspath(path)
        self.item = item
        self.truncated: str | None = None
        self._raw_size = os.path.getsize(self.path)
        self._file, self._raw = open_dump(self.path)
        self._line = 0

    @property
    def size(self) -> int:
        return self._raw_size

    @property
    def bytes_read(self) -> int:
        try:
            return self._raw.tell()
        except (OSError, ValueError):
            return self._raw_size

    def close(self) -> None:
        self._file.close()
        self._raw.close()

    def __enter__(self) -> DumpReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _fail(self, index: int, line: int, what: str, fix: str) -> DumpError:
        return DumpError(f"{self.path}: frame {index} (line {line}): {what}. {fix}")

    def _readline(self) -> bytes:
        self._line += 1
        return self._file.readline()

    def __iter__(self) -> Iterator[DumpFrame]:
        index = 0
        while True:
            head = self._readline()
            if not head:
                return
            if not head.strip():
                continue
            start = self._line
            if not head.startswith(b"ITEM: TIMESTEP"):
                raise self._fail(
                    index,
                    start,
                    f"expected 'ITEM: TIMESTEP', found {head[:60]!r}",
                    "Give a text dump written by 'dump custom' or 'dump local' "
                    "(binary, netCDF and H5MD dumps are not read here)",
                )
            lines = [self._readline() for _ in range(7)]
            if not lines[-1].endswith(b"\n"):
                self.truncated = (
                    f"{self.path}: frame {index} (line {start}) is cut off in its "
                    "header; it was dropped and the frames before it kept"
                )
                return
            step_text, n_text, box_item = lines[0], lines[2], lines[3]
            try:
                step = int(step_text)
                n = int(n_text)
            except ValueError:
                raise self._fail(
                    index,
                    start,
                    f"the step {step_text.strip()!r} or the count "
                    f"{n_text.strip()!r} is not an integer",
                    "The file is not a LAMMPS text dump, or it is corrupted",
                ) from None
            if not box_item.startswith(b"ITEM: BOX BOUNDS"):
                raise self._fail(
                    index,
                    start + 4,
                    f"expected 'ITEM: BOX BOUNDS', found {box_item[:60]!r}",
                    "Give a text dump of LAMMPS or LIGGGHTS",
                )
            flags = box_item.split()[3:]
            if len(flags) > 3 and flags[0] == b"xy":
                raise self._fail(
                    index,
                    start + 4,
                    "the box is triclinic (BOX BOUNDS xy xz yz)",
                    "Only orthogonal boxes are read; a drum needs no tilt",
                )
            periodic = np.array([f == b"pp" for f in flags[:3]] if len(flags) >= 3 else [False] * 3)
            try:
                box = np.array([lines[4 + k].split()[:2] for k in range(3)], dtype=np.float64)
            except ValueError:
                raise self._fail(
                    index, start + 5, "the box bounds are not numbers", "The file is corrupted"
                ) from None
            columns_line = self._readline()
            want = b"ITEM: " + self.item.encode()
            if not columns_line.startswith(want):
                if not columns_line.endswith(b"\n"):
                    self.truncated = (
                        f"{self.path}: frame {index} (line {start}) is cut off "
                        "in its header; it was dropped and the frames before "
                        "it kept"
                    )
                    return
                other = "dump local" if self.item == "ATOMS" else "dump custom"
                raise self._fail(
                    index,
                    self._line,
                    f"expected '{want.decode()} ...', found {columns_line[:40]!r}",
                    f"This looks like a {other} file; "
                    "check which file was passed as atoms and which as contacts",
                )
            columns = tuple(c.decode() for c in columns_line.split()[2:])
            block = b"".join(itertools.islice(self._file, n))
            self._line += n
            expected = n * len(columns)
            values, bad = _parse_block(block, n, len(columns))
            if bad is not None or values.size != expected or (n and not block.endswith(b"\n")):
                if self._file.peek(1) == b"":  # the file ends inside this frame
                    lines_read = block.count(b"\n")
                    self.truncated = (
                        f"{self.path}: frame {index} (step {step}, line {start}) "
                        f"is cut off ({lines_read} of {n} lines); it was "
                        "dropped and the frames before it kept"
                    )
                    return
                got = "non-numeric text" if bad is not None else f"{values.size} values"
                raise self._fail(
                    index,
                    start,
                    f"its block holds {got}, expected {n} rows of "
                    f"{len(columns)} numbers ({expected} values)",
                    "Every column must be numeric (drop 'element' or string "
                    "columns from the dump command) and every row complete",
                )
            yield DumpFrame(
                step, index, start, box, periodic, columns, values.reshape(n, len(columns))
            )
            index += 1


def _parse_block(block: bytes, n: int, ncol: int):
    """(values (n * ncol,) or None, the error) of a block of n rows of ncol numbers.

    pandas' C tokenizer with a one-space separator reads LAMMPS's rows at ~75 MB/s, 3-4x
    NumPy's ``fromstring`` (measured in benchmarks/bench_convert.py, identical float64
    values); rows padded with several spaces (a ``%20.15g`` format) give empty fields
    there, and fall back to ``fromstring``, which takes any whitespace.
    """
    if n == 0:
        return np.empty(0), None
    try:
        table = pd.read_csv(
            io.BytesIO(block), sep=" ", header=None, dtype=np.float64, engine="c", na_filter=True
        ).to_numpy()
        if table.shape[0] == n and table.shape[1] >= ncol:
            values, extra = table[:, :ncol], table[:, ncol:]
            # a trailing space per row (dump local) is an empty last field, nothing else
            if not np.isnan(values).any() and np.isnan(extra).all():
                return np.ascontiguousarray(values).reshape(-1), None
    except (ValueError, pd.errors.ParserError):
        pass
    with warnings.catch_warnings():
        # numpy warns (DeprecationWarning) instead of raising on a trailing token
        warnings.simplefilter("error")
        try:
            return np.fromstring(block, dtype=np.float64, sep=" "), None
        except (ValueError, DeprecationWarning) as exc:
            return None, exc


def require_columns(path: str, frame: DumpFrame, names, what: str, fix: str) -> list[int]:
    """Indices of ``names`` in ``frame``, or a :class:`MissingDataError` naming the absent ones."""
    missing = [c for c in names if c not in frame.columns]
    if missing:
        raise MissingDataError(
            f"{path}: frame {frame.index} (step {frame.step}) has no column "
            f"{', '.join(repr(c) for c in missing)} ({what}); its columns are "
            f"{' '.join(frame.columns)}. {fix}"
        )
    return [frame.columns.index(c) for c in names]


def scan_boxes(path):
    """(steps (T,), box bounds (T, 3, 2), periodic (T, 3), columns, first row) of a dump.

    Reads the headers of every frame and skips each block without parsing it, for
    readers (MDAnalysis's LAMMPSDUMP) that drop the box's lower corner and the ``pp``
    flags; ``columns`` and ``first row`` (float64) are frame 0's, to check such a reader's
    positions against. A frame cut off by the end of the file is not counted, as
    :class:`DumpReader` does not yield it.
    """
    path = os.fspath(path)
    steps, boxes, flags = [], [], []
    columns, row = (), np.empty(0)
    f, raw = open_dump(path)
    try:
        while True:
            head = f.readline()
            if not head:
                break
            if not head.strip():
                continue
            lines = [f.readline() for _ in range(8)]
            if not lines[-1].endswith(b"\n") or not head.startswith(b"ITEM: TIMESTEP"):
                break
            try:
                step, n = int(lines[0]), int(lines[2])
                box = np.array([lines[4 + k].split()[:2] for k in range(3)], dtype=np.float64)
            except ValueError:
                raise DumpError(
                    f"{path}: frame {len(steps)}: its header is not a LAMMPS dump "
                    "header (step, count, box bounds)"
                ) from None
            block = list(itertools.islice(f, n))
            if len(block) < n or (n and not block[-1].endswith(b"\n")):
                break
            if not steps and n:
                columns = tuple(c.decode() for c in lines[7].split()[2:])
                row = np.array(block[0].split(), dtype=np.float64)
            periodic = [b == b"pp" for b in lines[3].split()[3:6]]
            steps.append(step)
            boxes.append(box)
            flags.append(periodic + [False] * (3 - len(periodic)))
    finally:
        f.close()
        raw.close()
    return (
        np.asarray(steps, np.int64),
        np.asarray(boxes).reshape(-1, 3, 2),
        np.asarray(flags, bool).reshape(-1, 3),
        columns,
        row,
    )
