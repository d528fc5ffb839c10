"""Sphinx configuration of the granflow documentation (``make docs``).

The gallery (docs/examples/) is executed by the build. Examples share one small simulated
run, made once per build tree and cached in ``docs/_build/cache`` (environment variable
``GRANFLOW_EXAMPLE_CACHE``), so the build generates its own data and no binary is
committed.
"""

from __future__ import annotations

import os
import pathlib
import sys
import warnings

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

os.environ.setdefault("GRANFLOW_EXAMPLE_CACHE", str(HERE / "_build" / "cache"))
os.environ.setdefault("MPLBACKEND", "Agg")

import granflow  # noqa: E402

project = "granflow"
author = "granflow developers"
copyright = "2026, granflow developers"
release = version = granflow.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
]

templates_path = ["_templates"]
exclude_patterns = ["_build", "**/README.rst", "auto_examples/*.ipynb",
                    "auto_examples/*.py", "auto_examples/*.zip", "auto_examples/*.md5",
                    "auto_examples/*.codeobj.json"]
source_suffix = {".rst": "restructuredtext"}
root_doc = "index"

# -- API reference ---------------------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = True
autodoc_default_options = {"members": True, "inherited-members": False}
autodoc_typehints = "none"  # numpydoc renders the types of the docstrings
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()
numpydoc_xref_param_type = False

# Each public module gets a page listing its ``__all__`` (an autosummary table with one
# generated page per name), written at configuration time into gen_modules/ (git-ignored),
# so that the reference follows the code without hand-kept lists.
API_MODULES = {
    "granflow": "Top level",
    "granflow.dem": "Simulation (DEM engine)",
    "granflow.readers": "Readers",
    "granflow.fields": "Fields",
    "granflow.laws": "Laws and flow features",
    "granflow.plot": "Plots",
    "granflow.report": "Report",
    "granflow.sweep": "Sweeps",
}


def _public_names(modname: str) -> list[str]:
    import importlib

    mod = importlib.import_module(modname)
    names = list(getattr(mod, "__all__", []))
    if modname == "granflow":
        # the lazy top level: document the names, not the subpackages or the version
        names = [n for n in names if n not in granflow._SUBPACKAGES and n != "__version__"]
    out = []
    for n in names:
        try:
            obj = getattr(mod, n)
        except Exception:  # noqa: BLE001 - a name whose module is not in this build
            continue
        if callable(obj) or isinstance(obj, type):
            out.append(n)
    return out


def _write_api_pages() -> None:
    gen = HERE / "gen_modules"
    gen.mkdir(exist_ok=True)
    for modname, title in API_MODULES.items():
        try:
            names = _public_names(modname)
        except ImportError:
            names = None
        heading = f"{title}: ``{modname}``"
        lines = [heading, "=" * len(heading), ""]
        if names is None:
            lines += [f"``{modname}`` is not part of this build.", ""]
        else:
            lines += [f".. automodule:: {modname}", "   :no-members:", "",
                      f".. currentmodule:: {modname}", ""]
            if names:
                lines += [".. autosummary::", "   :toctree: .", "   :nosignatures:", ""]
                lines += [f"   {n}" for n in names] + [""]
        text = "\n".join(lines)
        path = gen / f"api_{modname.replace('.', '_')}.rst"
        if not path.is_file() or path.read_text() != text:
            path.write_text(text)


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
    "capture_repr": ("_repr_html_", "__repr__"),
    "plot_gallery": "True",
}

warnings.filterwarnings("ignore", category=UserWarning,
                        message="Matplotlib is currently using agg")
nitpicky = False
