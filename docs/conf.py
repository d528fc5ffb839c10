"""Sphinx configuration of the granflow documentation (``make docs``).

The gallery (docs/examples/) is executed by the build. Examples share the example runs of
:mod:`granflow.data`, simulated once per build tree and cached in ``docs/_build/cache``
(environment variable ``GRANFLOW_DATA``), so the build generates its own data and no
binary is committed.

The pages render offline: math is MathJax served from the build's own ``_static/``
(``sphinx-mathjax-offline``), and the build fails when a page loads a script or a style
sheet from another host (:func:`_check_offline`).
"""

from __future__ import annotations

import os
import pathlib
import sys
import warnings

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

os.environ.setdefault("GRANFLOW_DATA", str(HERE / "_build" / "cache"))
os.environ.setdefault("MPLBACKEND", "Agg")

import granflow  # noqa: E402 - the checkout, put first on sys.path above, is documented

project = "granflow"
author = "granflow developers"
copyright = "2026, granflow developers"
release = version = granflow.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax from _static/, not a CDN (its module name has dashes)
    "sphinx.ext.viewcode",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
]

templates_path = ["_templates"]
exclude_patterns = [
    "_build",
    "**/README.rst",
    "auto_examples/*.ipynb",
    "auto_examples/*.py",
    "auto_examples/*.zip",
    "auto_examples/*.md5",
    "auto_examples/*.codeobj.json",
]
source_suffix = {".rst": "restructuredtext"}
root_doc = "index"

# -- API reference ---------------------------------------------------------------------
autodoc_default_options = {"members": True, "inherited-members": False}
autodoc_typehints = "none"  # numpydoc renders the types of the docstrings
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()
numpydoc_xref_param_type = False

# Each public module gets a page (written at configuration time into gen_modules/,
# git-ignored): a summary table of its ``__all__`` and the full numpydoc entry of every
# name, so that the reference follows the code without hand-kept lists. The top level
# re-exports names documented in their home modules, so its page only links to them
# (documenting them twice would duplicate the object descriptions).
API_MODULES = {
    "granflow": "Top level",
    "granflow.h5md": "File format (H5MD)",
    "granflow.dem": "Simulation (DEM engine)",
    "granflow.readers": "Readers",
    "granflow.fields": "Fields",
    "granflow.laws": "Constitutive laws",
    "granflow.features": "Flow features",
    "granflow.plot": "Plots",
    "granflow.report": "Report",
    "granflow.sweep": "Sweeps",
    "granflow.data": "Example runs",
}


def _public(modname: str) -> list[tuple[str, object]]:
    import importlib

    mod = importlib.import_module(modname)
    names = list(getattr(mod, "__all__", []))
    if modname == "granflow":
        names = [n for n in names if n not in granflow._SUBPACKAGES and n != "__version__"]
    out = []
    for n in names:
        try:
            obj = getattr(mod, n)
        except Exception:  # noqa: BLE001 - a name whose module is not in this build
            continue
        if callable(obj) or isinstance(obj, type):
            out.append((n, obj))
    return out


def _summary(obj) -> str:
    """First sentence of a docstring, as safe inline rst (balanced literals, no pipes)."""
    import inspect
    import re

    doc = inspect.getdoc(obj) or ""
    para = " ".join(doc.strip().split("\n\n")[0].split())
    m = re.search(r"\.(\s|$)", para)
    first = para[: m.start() + 1] if m else para
    if first.count("``") % 2 or first.count("`") % 2 or first.count("$") % 2:
        first = para
    if first.count("``") % 2 or first.count("`") % 2:
        first = first.replace("`", "")
    return _escape_pipes(first)


def _home(obj, modname: str) -> str:
    """The API module whose page documents ``obj`` (its defining package)."""
    home = getattr(obj, "__module__", modname) or modname
    best = modname
    for candidate in API_MODULES:
        if candidate != "granflow" and (home == candidate or home.startswith(candidate + ".")):
            best = candidate
    return best


def _write_api_pages() -> None:
    import inspect

    gen = HERE / "gen_modules"
    gen.mkdir(exist_ok=True)
    for modname, title in API_MODULES.items():
        heading = f"{title}: ``{modname}``"
        lines = [heading, "=" * len(heading), ""]
        try:
            members = _public(modname)
        except ImportError:
            members = None
        if members is None:
            lines += [f"``{modname}`` is not part of this build.", ""]
        else:
            lines += [
                f".. automodule:: {modname}",
                "   :no-members:",
                "",
                f".. currentmodule:: {modname}",
                "",
            ]
            if members:
                lines += [".. list-table::", "   :widths: 30 70", ""]
                for name, obj in members:
                    home = _home(obj, modname)
                    if home == modname:
                        lines.append(f"   * - :obj:`~{modname}.{name}`")
                    else:  # a re-export: link to the entry in its home module
                        lines.append(f"   * - :obj:`{modname}.{name} <{home}.{name}>`")
                    lines.append(f"     - {_summary(obj)}")
                lines.append("")
            if modname != "granflow":
                for name, obj in members:
                    if _home(obj, modname) != modname:
                        continue
                    if isinstance(obj, type):
                        lines += [
                            f".. autoclass:: {name}",
                            "   :members:",
                            "   :show-inheritance:",
                            "",
                        ]
                    elif inspect.isroutine(obj):
                        lines += [f".. autofunction:: {name}", ""]
                    else:  # a callable object that is neither: its class documents it
                        lines += [f".. autodata:: {name}", "   :annotation:", ""]
        text = "\n".join(lines)
        path = gen / f"api_{modname.replace('.', '_')}.rst"
        if not path.is_file() or path.read_text() != text:
            path.write_text(text)


def _escape_pipes(text: str) -> str:
    """Escape ``|`` outside inline literals and roles: ``|v|`` is a norm, not a substitution."""
    import re

    parts = re.split(r"(``.*?``|:[a-z:]+:`[^`]*`)", text)
    return "".join(p if i % 2 else p.replace("|", "\\|") for i, p in enumerate(parts))


def _docstring_pipes(app, what, name, obj, options, lines):
    """Docstrings across granflow write norms as |v| and |tau|_J; escape them for rst.

    Lines of literal blocks (after ``::`` or doctest ``>>>``) and table borders are kept.
    """
    literal = False
    for k, line in enumerate(lines):
        stripped = line.strip()
        if literal and stripped and not line.startswith((" ", "\t")):
            literal = False
        # doctest lines, grid-table borders and rows, rst line blocks ("| text")
        if stripped.startswith((">>>", "...", "+-", "+=", "| ")) or literal:
            pass
        elif "|" in line:
            lines[k] = _escape_pipes(line)
        if stripped.endswith("::"):
            literal = True


def _example_report(app, exception):
    """Write ``granflow report`` of the gallery's run into the HTML output (report-example/)."""
    if exception is not None or app.builder.format != "html":
        return
    import matplotlib

    matplotlib.use("Agg")
    from granflow.data import drum_run
    from granflow.report import report

    # the gallery's drum has a ~4-bead flowing layer: bins of 1.5 d resolve its slices
    rep = report(
        drum_run(),
        pathlib.Path(app.outdir) / "report-example",
        bin_size=1.5,
        title="granflow report of the gallery's drum run",
    )
    if rep.notes:
        from sphinx.util import logging

        logging.getLogger(__name__).warning(
            "example report: %d figure(s) not drawn: %s",
            len(rep.notes),
            "; ".join(f"{f.name}: {f.note}" for f in rep.notes),
        )


def _check_offline(app, exception):
    """Warn (an error under ``-W``) for each page that loads a script or style from a host.

    The docs are read offline (a CI artefact, a laptop on a train): every script, style
    sheet and font must come from the build itself.
    """
    import re

    if exception is not None or app.builder.format != "html":
        return
    remote = re.compile(r"<(?:script|link)\b[^>]*?\b(?:src|href)=[\"']((?:https?:)?//[^\"']+)")
    out = pathlib.Path(app.outdir)
    # this build's pages (not stale ones of an earlier build in the same folder) and the
    # example report written beside them
    pages = [out / app.builder.get_target_uri(doc) for doc in sorted(app.env.found_docs)]
    pages += sorted((out / "report-example").glob("*.html"))
    found = {}
    for page in (p for p in pages if p.is_file()):
        urls = remote.findall(page.read_text(encoding="utf-8", errors="replace"))
        if urls:
            found[page.relative_to(out)] = sorted(set(urls))
    if found:
        from sphinx.util import logging

        first = next(iter(found))
        logging.getLogger(__name__).warning(
            "%d page(s) load scripts or styles from another host, so they do not render "
            "offline; e.g. %s loads %s",
            len(found),
            first,
            ", ".join(found[first]),
        )


def setup(app):
    app.connect("autodoc-process-docstring", _docstring_pipes, priority=600)
    app.connect("build-finished", _example_report)
    app.connect("build-finished", _check_offline)


_write_api_pages()

# -- HTML ------------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"granflow {release}"
html_static_path: list[str] = []
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
}
html_last_updated_fmt = None

# -- gallery ---------------------------------------------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": ["examples"],
    "gallery_dirs": ["auto_examples"],
    "filename_pattern": r"/plot_",
    "ignore_pattern": r"/_",
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": False,
    "only_warn_on_example_error": False,
    "matplotlib_animations": False,
    "image_scrapers": ("matplotlib",),
    "reset_modules": ("matplotlib",),
    "show_memory": False,
    "min_reported_time": 1,
    # the execution-times pages load their table scripts from a CDN: not offline
    "write_computation_times": False,
    "capture_repr": ("_repr_html_", "__repr__"),
    "plot_gallery": "True",
}

warnings.filterwarnings("ignore", category=UserWarning, message="Matplotlib is currently using agg")
nitpicky = False
