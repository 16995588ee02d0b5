"""A self-contained HTML page built from sections of figures, tables and text.

:class:`ReportBuilder` collects items per section (the idea is MNE-Python's
``Report.add_figure(fig, title, *, caption, section)``) and renders them
through the Jinja template ``pipeline/outputs/templates/report.html.j2``.
Figures are embedded in the page: the run report's as inline SVG written by
:mod:`pipeline.outputs.svgfigure` (drawn by the browser), matplotlib figures
(the campaign report's) as base64 PNG drawn once; the page opens offline and
refers to no external resource at all. The run report (:mod:`pipeline.outputs.run_report`)
and the campaign report (:mod:`pipeline.outputs.campaign_report`) are built
with it.
"""

from __future__ import annotations

import base64
import datetime as _dt
import functools
import io
import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import pyarrow as pa
from jinja2 import Environment, FileSystemLoader, Template, select_autoescape

from pipeline.outputs.svgfigure import Figure as SvgFigure
from pipeline.versions import railvib_version

if TYPE_CHECKING:
    from matplotlib.figure import Figure

FIG_DPI = 72  # PNG resolution of embedded figures
MAX_TABLE_ROWS = 2000  # rows shown per table (the Parquet tables have them all)
TEMPLATES = Path(__file__).parent / "templates"
NOT_COMPUTED = "not computed"


@dataclass
class _Section:
    """One section of the page: an anchor id, a heading and its items in order."""

    id: str
    title: str
    items: list[dict] = field(default_factory=list)


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "section"


@dataclass(frozen=True)
class Link:
    """A table cell linking to a relative path (never an external URL)."""

    text: str
    href: str


def format_value(v: object) -> str:
    """A table cell: 4 significant digits for floats, ``-`` for null, lists in brackets."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return "-"
        return f"{v:.4g}"
    if isinstance(v, Link):
        return v.text
    if isinstance(v, list | tuple):
        return "[" + ", ".join(format_value(x) for x in v) + "]"
    return str(v)


def _cell(v: object) -> dict:
    if isinstance(v, Link):
        return {"text": v.text, "href": v.href}
    return {"text": format_value(v), "href": None}


def _numeric(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


class ReportBuilder:
    """Sections of figures, tables and text, rendered to one self-contained HTML page.

    Parameters
    ----------
    title : str
        Page title.
    subtitle : str
        A line under the title.
    dpi : int
        Resolution of embedded PNG figures.
    """

    def __init__(self, title: str, subtitle: str = "", dpi: int = FIG_DPI) -> None:
        self.title = title
        self.subtitle = subtitle
        self.dpi = dpi
        self._sections: dict[str, _Section] = {}
        self.n_figures = 0

    def add_section(self, title: str) -> _Section:
        """The section called ``title``, created (in order of first use) when new."""
        if title not in self._sections:
            self._sections[title] = _Section(_slug(title), title)
        return self._sections[title]

    def _add(self, section: str, item: dict) -> None:
        sec = self.add_section(section)
        item.setdefault("id", f"{sec.id}-{len(sec.items)}")
        sec.items.append(item)

    def add_text(self, text: str, *, section: str) -> None:
        """A paragraph."""
        self._add(section, {"kind": "text", "text": text})

    def add_missing(self, what: str, *, section: str, why: str = "") -> None:
        """A visible "not computed" note for ``what``."""
        text = f"{what}: {NOT_COMPUTED}" + (f" ({why})" if why else "")
        self._add(section, {"kind": "missing", "text": text})

    def add_figure(
        self, fig: SvgFigure | Figure, title: str, *, caption: str = "", section: str
    ) -> None:
        """Embed a figure: an SVG figure inline, a matplotlib figure as a base64 PNG.

        Each is written once: the SVG text as is; the matplotlib figure drawn
        once without a layout engine (a layout engine makes ``savefig`` draw
        twice) and then released.
        """
        item = {"kind": "figure", "title": title, "caption": caption}
        if isinstance(fig, SvgFigure):
            item["svg"] = fig.to_svg(f"fig{self.n_figures}")
        else:
            buf = io.BytesIO()
            if fig.get_layout_engine() is not None:
                fig.get_layout_engine().execute(fig)  # the layout once, then a single draw
                fig.set_layout_engine(None)
            fig.savefig(buf, format="png", dpi=self.dpi)
            fig.clear()
            item["png"] = base64.b64encode(buf.getvalue()).decode("ascii")
        self._add(section, item)
        self.n_figures += 1

    def add_table(
        self,
        rows: pa.Table | Sequence[Mapping] | None,
        title: str,
        *,
        section: str,
        columns: Sequence[str] | None = None,
        caption: str = "",
        empty_text: str = "no rows",
        row_class: Callable[[Mapping], str | None] | None = None,
        name: str = "",
    ) -> None:
        """A table of ``rows`` (a pyarrow table or mappings) with ``columns`` (default: all).

        ``row_class`` maps a row to a CSS class (``good``/``bad``) or None; at most
        :data:`MAX_TABLE_ROWS` rows are shown, and the caption says so. ``name``
        (default: from the title) is the table's ``data-name``.
        """
        title = "" if title == section else title  # the section heading says it already
        data = rows.to_pylist() if isinstance(rows, pa.Table) else list(rows or [])
        cols = list(columns) if columns else (list(data[0]) if data else [])
        shown = data[:MAX_TABLE_ROWS]
        if len(data) > len(shown):
            caption = f"{caption} First {len(shown)} of {len(data)} rows.".strip()
        align = ["" if shown and _numeric(shown[0].get(c)) else "text" for c in cols]
        self._add(
            section,
            {
                "kind": "table",
                "title": title,
                "name": name or _slug(title),
                "columns": cols,
                "align": align,
                "rows": [[_cell(r.get(c)) for c in cols] for r in shown],
                "row_classes": [(row_class(r) if row_class else "") or "" for r in shown],
                "caption": caption,
                "empty_text": empty_text,
            },
        )

    def add_pre(self, text: str, title: str = "", *, section: str) -> None:
        """Preformatted text (JSON, logs)."""
        self._add(section, {"kind": "pre", "title": title, "text": text})

    def add_list(self, values: Iterable[str], title: str = "", *, section: str) -> None:
        """An ordered list (a channel's processing steps)."""
        self._add(section, {"kind": "list", "title": title, "entries": list(values)})

    def render(self) -> str:
        """The whole page as HTML."""
        return report_template().render(
            title=self.title,
            subtitle=self.subtitle,
            sections=list(self._sections.values()),
            version=railvib_version(),
            created=_dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        )


def report_template() -> Template:
    """The reports' page template, compiled once a process.

    A pool's parent compiles it before its workers fork, so they and its campaign report
    share the compiled template (0.1-0.3 s to compile).
    """
    return _environment().get_template("report.html.j2")


@functools.cache
def _environment() -> Environment:
    """The template environment, one per process: the run's and the campaign's reports share its
    compiled template (~0.1-0.3 s to compile). jinja checks the file's modification time on each
    ``get_template``, so an edited template is still picked up.
    """
    return Environment(
        loader=FileSystemLoader(str(TEMPLATES)), autoescape=select_autoescape(["html", "j2"])
    )
