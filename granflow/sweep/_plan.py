"""The plan of a sweep: its speeds, and the chain of runs of each seed (no simulation).

Speed k of a chain settles from the last frame of the settling run of speed k − 1, so a
chain is ordered by increasing speed and :func:`plan` fixes every file path before any
task runs; running the same plan again finds the same files, which is what makes a sweep
resumable.
"""

from __future__ import annotations

import math
import os
import pathlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from granflow.errors import SweepError

__all__ = ["REFERENCE_RPM", "RunSpec", "parse_rpm", "plan", "rpm_name"]

#: the reference's test space (rpm)
REFERENCE_RPM = (7, 14, 21, 28, 35, 42, 49, 56, 63)


def parse_rpm(text: str | Sequence[float]) -> list[float]:
    """Speeds from ``"7:63:7"`` (start:stop:step, stop included), ``"7,35,63"`` or a list.

    Parameters
    ----------
    text : str or sequence of float
        A range ``start:stop:step`` (the stop is included), a comma-separated list, or
        the speeds themselves (rpm).

    Returns
    -------
    list of float
        The speeds in increasing order.

    Raises
    ------
    SweepError
        When the text is not a range or list of positive numbers, or a speed repeats.

    Examples
    --------
    >>> parse_rpm("7:21:7")
    [7.0, 14.0, 21.0]
    """
    if not isinstance(text, str):
        try:
            values = [float(v) for v in text]
        except (TypeError, ValueError):
            raise SweepError(f"rpm {text!r}: expected speeds in rpm (numbers)") from None
    else:
        t = text.strip()
        try:
            if ":" in t:
                parts = [float(p) for p in t.split(":")]
                if len(parts) != 3 or parts[2] <= 0:
                    raise ValueError
                start, stop, step = parts
                n = int(math.floor((stop - start) / step + 1e-9)) + 1
                values = [start + k * step for k in range(max(n, 0))]
            else:
                values = [float(p) for p in t.split(",") if p.strip()]
        except ValueError:
            raise SweepError(
                f"--rpm {text!r}: expected start:stop:step (e.g. 7:63:7, stop included) or a "
                "comma-separated list (e.g. 7,35,63) of positive speeds in rpm"
            ) from None
    if not values or any(not np.isfinite(v) or v <= 0 for v in values):
        raise SweepError(
            f"--rpm {text!r}: expected at least one positive speed in rpm, got {values}"
        )
    if len(set(values)) != len(values):
        raise SweepError(f"--rpm {text!r}: speeds repeat ({values}); give each speed once")
    return sorted(values)


def rpm_name(rpm: float) -> str:
    """The file stem of a speed: ``rpm035``, or ``rpm007p500`` for 7.5 rpm."""
    return f"rpm{rpm:03.0f}" if float(rpm).is_integer() else f"rpm{rpm:07.3f}".replace(".", "p")


@dataclass(frozen=True)
class RunSpec:
    """One speed of one chain: where its two runs go and how long they last.

    ``settle_path`` is the settling run (started from the previous speed's settled state,
    or from the grid for the first speed), ``run_path`` the production run started from
    its last frame; ``settle`` and ``duration`` are their simulated times (s).
    """

    rpm: float
    seed: int
    index: int
    settle_path: str
    run_path: str
    settle: float
    duration: float
    snapshot_every: int
    settle_snapshot_every: int
    dt: float | None
    threads: int | None
    scene: dict = field(default_factory=dict)


def plan(
    rpm: Iterable[float] | str,
    out_dir: str | os.PathLike,
    *,
    seeds: Sequence[int] = (0,),
    scene: dict | None = None,
    settle: float = 1.0,
    duration: float = 2.0,
    snapshot_every: int = 10_000,
    settle_snapshot_every: int | None = None,
    dt: float | None = None,
    threads: int | None = None,
) -> list[list[RunSpec]]:
    """The chains of a sweep, one per seed, each in increasing speed (no simulation).

    Parameters
    ----------
    rpm, out_dir, seeds, scene, settle, duration, snapshot_every, settle_snapshot_every, dt, threads
        As in :func:`granflow.sweep.sweep`.

    Returns
    -------
    list of list of RunSpec
        One chain per seed: ``DIR/settle/rpm035.h5`` and ``DIR/rpm035.h5`` for one seed,
        ``DIR/seed<k>/...`` for several.

    Raises
    ------
    SweepError
        For bad speeds, non-positive durations or snapshot intervals, or a scene that sets
        ``rpm`` or ``seed`` itself.

    Examples
    --------
    >>> (chain,) = plan("7:21:7", "sweep")
    >>> [s.run_path for s in chain]
    ['sweep/rpm007.h5', 'sweep/rpm014.h5', 'sweep/rpm021.h5']
    """
    rpms = parse_rpm(rpm if isinstance(rpm, str) else list(rpm))
    out = pathlib.Path(out_dir)
    if settle <= 0 or duration <= 0:
        raise SweepError(
            f"settle and duration must be positive (s); got settle={settle}, duration={duration}"
        )
    if snapshot_every < 1:
        raise SweepError(f"snapshot_every must be a positive number of steps, got {snapshot_every}")
    scene = dict(scene or {})
    bad = {"rpm", "seed"} & set(scene)
    if bad:
        raise SweepError(
            f"scene parameters {sorted(bad)} are set by the sweep itself (rpm= and "
            "seeds=); remove them from scene"
        )
    chains = []
    for seed in seeds:
        base = out if len(seeds) == 1 else out / f"seed{seed}"
        chain = []
        for k, r in enumerate(rpms):
            name = rpm_name(r) + ".h5"
            chain.append(
                RunSpec(
                    rpm=r,
                    seed=int(seed),
                    index=k,
                    settle_path=str(base / "settle" / name),
                    run_path=str(base / name),
                    settle=float(settle),
                    duration=float(duration),
                    snapshot_every=int(snapshot_every),
                    settle_snapshot_every=int(settle_snapshot_every or snapshot_every),
                    dt=dt,
                    threads=threads,
                    scene=scene,
                )
            )
        chains.append(chain)
    return chains
