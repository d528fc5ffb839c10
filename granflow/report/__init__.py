"""Reports: the reference study's figure set for one run or a sweep, as HTML.

:func:`report` opens a run (or the runs of a sweep), pools its snapshots into windows,
derives the fields, runs the analyses of granflow's laws and features and writes one PNG
per figure (:data:`FIGURES`) and an ``index.html`` that shows them with captions. A sweep
(an ``rpm`` dimension) gets the 3 × 3 panel layout of the reference, one panel per speed on
a shared colour scale. A figure whose analysis fails on the data — a fit with too few bins,
a bed too thin for a surface — becomes a captioned note in ``index.html`` that says why,
never a crash.

``granflow.report`` is this package and the function is ``granflow.report.report``
(``gf.report.report("run.h5")``), as ``granflow.sweep.sweep`` runs a sweep.

The package is split by job: ``_context`` (opening the run or sweep, the series and the
parameters the figures need), ``_figures`` (the table of figures and one function each),
``_html`` (writing ``index.html`` and ``report.json``), ``_report`` (:func:`report`) and
``_cli`` (the ``granflow report`` command). It reads sweeps through
:func:`granflow.readers.open_sweep` and does not import :mod:`granflow.sweep`.
"""

from __future__ import annotations

from ._cli import add_parser
from ._figures import FIGURES, Figure
from ._html import Report
from ._report import report

__all__ = ["FIGURES", "Figure", "Report", "report", "add_parser"]
