"""The page of a report: ``index.html`` and ``report.json``, and the folder they go in.

The page is one self-contained HTML file (inline CSS, relative image paths, no script), so
it opens from the disk, in a browser or a notebook. ``report.json`` holds the same entries
as data. A folder that refuses a write leaves nothing half-written behind.
"""

from __future__ import annotations

import contextlib
import html
import json
import pathlib
from dataclasses import dataclass, field

from ._figures import FIGURES, Figure

__all__ = ["Report", "ReportWriteError", "make_folder", "page", "remove_written", "write_page"]


@dataclass
class Report:
    """What :func:`report` wrote: the ``index.html`` path and every figure entry."""

    index: pathlib.Path
    figures: list[Figure] = field(default_factory=list)

    @property
    def written(self) -> list[Figure]:
        """The figures whose PNG was written."""
        return [f for f in self.figures if f.ok]

    @property
    def notes(self) -> list[Figure]:
        """The figures replaced by a note saying why."""
        return [f for f in self.figures if not f.ok]


_CSS = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 80em; color: #222; }
h1 { font-size: 1.5em; } table { border-collapse: collapse; margin-bottom: 1em; }
td, th { padding: 0.15em 0.8em; border-bottom: 1px solid #ddd; text-align: left; }
.grid { display: flex; flex-wrap: wrap; gap: 1.2em; }
figure { margin: 0; flex: 1 1 28em; max-width: 40em; }
figure img { width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: 0.9em; margin-top: 0.3em; }
.note { background: #fff6e0; border: 1px solid #e8c872; padding: 0.8em; }
.note code { white-space: pre-wrap; font-size: 0.85em; }
pre.details { font-size: 0.8em; background: #f6f6f6; padding: 0.5em; white-space: pre-wrap; }
"""


def page(title: str, info: dict[str, str], figures: list[Figure], out_dir: pathlib.Path) -> str:
    """The text of ``index.html``: the parameters table, then each figure or its note."""
    rows = "\n".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in info.items()
    )
    items = []
    for f in figures:
        cap = html.escape(f.caption)
        if f.ok:
            src = html.escape(f.path.relative_to(out_dir).as_posix())
            details = f'<pre class="details">{html.escape(f.details)}</pre>' if f.details else ""
            items.append(
                f'<figure id="{f.name}"><img src="{src}" alt="{html.escape(f.name)}">'
                f"<figcaption><b>{html.escape(f.name)}</b>. {cap}</figcaption>"
                f"{details}</figure>"
            )
        else:
            items.append(
                f'<figure id="{f.name}" class="note"><figcaption><b>{html.escape(f.name)}'
                f"</b>. {cap}</figcaption><p>Not drawn for this data: "
                f"<code>{html.escape(f.note or '')}</code></p></figure>"
            )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>\n"
        f"<h1>{html.escape(title)}</h1>\n<table>{rows}</table>\n"
        f'<div class="grid">\n' + "\n".join(items) + "\n</div>\n</body></html>\n"
    )


class ReportWriteError(OSError):
    """The report folder refused a write (one line on the command line)."""


def make_folder(out_dir: pathlib.Path) -> bool:
    """Create ``out_dir``; whether it was new (so a failed report removes it)."""
    created = not out_dir.exists()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportWriteError(
            f"{out_dir}: cannot create the report folder ({exc.strerror or exc}). Fix: "
            "choose another folder with -o"
        ) from None
    return created


def remove_written(out_dir: pathlib.Path, created: bool) -> None:
    """Remove what a failed report wrote into ``out_dir``, and the folder if it made it."""
    names = [f"{name}.png" for name in FIGURES] + ["index.html", "report.json"]
    for name in names:
        with contextlib.suppress(OSError):
            (out_dir / name).unlink(missing_ok=True)
    if created:
        with contextlib.suppress(OSError):
            out_dir.rmdir()


def write_page(
    out_dir: pathlib.Path, title: str, info: dict[str, str], figures: list[Figure]
) -> Report:
    """Write ``index.html`` and ``report.json`` into ``out_dir``; the :class:`Report`."""
    index = out_dir / "index.html"
    index.write_text(page(title, info, figures, out_dir), encoding="utf-8")
    # the same page as data, for scripts comparing runs
    summary = {
        "title": title,
        "info": info,
        "figures": [
            {
                "name": f.name,
                "caption": f.caption,
                "png": f.path.name if f.ok else None,
                "note": f.note,
                "details": f.details,
            }
            for f in figures
        ],
    }
    (out_dir / "report.json").write_text(
        json.dumps(summary, indent=1, ensure_ascii=False), encoding="utf-8"
    )
    return Report(index=index, figures=figures)
