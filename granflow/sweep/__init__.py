"""Sweeps: the test space of the reference, several drum speeds on dask.distributed.

The reference study ran the drum at 7, 14, …, 63 rpm, each speed starting from the settled
state of the next slower one (thesis §3.4). :func:`sweep` does the same as a graph of dask
tasks: for each seed a *chain* of settling runs (speed k starts from the last frame of the
settling run of speed k − 1), and off each settling run the production run of that speed.
Production runs of slow speeds therefore overlap with the settling of faster ones, and
independent chains (several seeds) run side by side. Tasks go to a
``distributed.LocalCluster`` by default, or to an existing cluster (``scheduler=``).

Files: ``DIR/settle/rpm035.h5`` (settling) and ``DIR/rpm035.h5`` (production) for one
seed; ``DIR/seed<k>/...`` for several. ``DIR/sweep.json`` (:data:`MANIFEST`) records the
parameters, so that running the same command again **resumes**: a complete run file is
kept as it is, a partial one is continued with ``simulate(resume=True)`` (the result equals
an uninterrupted run), a missing one is started. Nothing finished is ever lost.

:func:`open_sweep` (:func:`granflow.readers.open_sweep`, re-exported here) opens the
production runs as one Dataset with an ``rpm`` dimension, so every analysis of
:mod:`granflow.fields`, :mod:`granflow.laws` and :mod:`granflow.features` applies across
speeds.

The package is split by job: ``_plan`` (the speeds and the chains of :class:`RunSpec`),
``_run`` (the dask tasks, :func:`run_complete`, resuming), ``_manifest`` (writing
``sweep.json``; reading a sweep folder is the readers' job) and ``_cli`` (the
``granflow sweep`` command).
"""

from __future__ import annotations

from granflow.errors import SweepError

from ._cli import add_parser
from ._plan import REFERENCE_RPM, RunSpec, parse_rpm, plan
from ._run import SweepResult, run_complete, sweep

__all__ = [
    "REFERENCE_RPM",
    "MANIFEST",
    "RunSpec",
    "SweepResult",
    "SweepError",
    "parse_rpm",
    "plan",
    "sweep",
    "open_sweep",
    "run_complete",
    "add_parser",
]


def __getattr__(name: str):
    # the reading side of a sweep lives in granflow.readers (below this package in the
    # layers), whose import pulls in MDAnalysis: imported on first use so that
    # `granflow sweep --help` stays fast
    if name == "open_sweep":
        from granflow.readers import open_sweep

        return open_sweep
    if name == "MANIFEST":
        from granflow.readers import SWEEP_MANIFEST

        return SWEEP_MANIFEST
    raise AttributeError(f"module 'granflow.sweep' has no attribute {name!r}")
