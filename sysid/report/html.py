"""One self-contained HTML page per fit or diagnosis: a verdict line, tables, interactive plots, provenance.

The page is built from sections (:class:`Page`); tables take their numbers from the JSON report the command
writes, each number wrapped in a :class:`Num` that carries its JSON pointer (RFC 6901) into that report, so
the page shows the report's own values (formatted by :func:`fmt_value`) and a reader or a test can trace each
one back. Plots are plotly figures; plotly's JavaScript bundle is written into the page once
(``include_plotlyjs=True``), so the file opens offline in any current browser. Long traces are thinned for
display only (:func:`thin`: the minimum and maximum of each bucket, so peaks stay), never for the numbers.
"""

from __future__ import annotations

import html
import shlex
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sysid.output import write_atomic
from sysid.provenance import now_utc, tool_version

PLOT_POINTS = 2000  # at most this many points of one trace are drawn (display only)
COLORS = {"measured": "#555555", "baseline": "#d62728", "improved": "#1f77b4", "other": "#2ca02c"}
MISMATCH_FILL = "rgba(255,165,0,0.18)"  # located mismatch windows on a time axis
DECIMATION_NOTE = (
    f"Traces longer than {PLOT_POINTS} points are thinned for display (the minimum and maximum of each bucket "
    "of samples, so peaks stay); every number in the tables is computed on all samples."
)


@dataclass(frozen=True)
class Num:
    """A value from the JSON report and its JSON pointer there (``/motors/1/params/J/value``)."""

    value: Any
    path: str


def pointer(*parts: Any) -> str:
    """The JSON pointer (RFC 6901) of the key sequence ``parts``: ``pointer("a", 0, "b") == "/a/0/b"``."""
    return "".join("/" + str(p).replace("~", "~0").replace("/", "~1") for p in parts)


def resolve(report: Any, path: str) -> Any:
    """The value at JSON pointer ``path`` in ``report`` (KeyError or IndexError when it is not there)."""
    node = report
    for raw in path.split("/")[1:]:
        key = raw.replace("~1", "/").replace("~0", "~")
        node = node[int(key)] if isinstance(node, list) else node[key]
    return node


def fmt_value(v: Any) -> str:
    """How the page writes a report value: floats to 6 significant digits, None as a dash, the rest as text."""
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _cell(x: Any) -> str:
    """HTML of one table cell's content: a :class:`Num` (tagged with its pointer), a list, or text."""
    if isinstance(x, Num):
        if isinstance(x.value, list) and all(not isinstance(v, Mapping) for v in x.value):  # inline
            return "[" + ", ".join(_cell(Num(v, f"{x.path}/{i}")) for i, v in enumerate(x.value)) + "]"
        if isinstance(x.value, Mapping):  # one line per key
            return "<br>".join(
                f"{html.escape(str(k))}: {_cell(Num(v, x.path + pointer(k)))}" for k, v in x.value.items()
            )
        if isinstance(x.value, list):  # a list of objects: one block per item
            return "<hr>".join(_cell(Num(v, f"{x.path}/{i}")) for i, v in enumerate(x.value))
        cls = "num" if isinstance(x.value, (int, float)) and not isinstance(x.value, bool) else "val"
        return f'<span class="{cls}" data-path="{html.escape(x.path)}">{html.escape(fmt_value(x.value))}</span>'
    if isinstance(x, Raw):
        return x.html
    return html.escape(fmt_value(x))


@dataclass(frozen=True)
class Raw:
    """Cell content that is already HTML (built by this module's helpers only)."""

    html: str


def flat_rows(obj: Any, path: str = "", skip: Iterable[str] = (), label: str = "") -> list[list[Any]]:
    """``[key, Num]`` rows for every leaf of ``obj`` (nested dicts give ``a.b`` keys, lists of dicts ``a[0].b``).

    Leaves are scalars and lists of scalars; ``skip`` names top-level keys to leave out. This is how a page
    shows report keys it has no dedicated section for (a key added to the report later still appears).
    """
    rows: list[list[Any]] = []
    skip = set(skip)
    if isinstance(obj, Mapping):
        for k, v in obj.items():
            if k in skip:
                continue
            rows += flat_rows(v, f"{path}{pointer(k)}", (), f"{label}.{k}" if label else str(k))
    elif isinstance(obj, list) and any(isinstance(v, (Mapping, list)) for v in obj):
        for i, v in enumerate(obj):
            rows += flat_rows(v, f"{path}/{i}", (), f"{label}[{i}]")
    else:
        rows.append([label, Num(obj, path)])
    return rows


def records(items: Sequence[Mapping[str, Any]], path: str, first: Sequence[str] = ()) -> tuple[list[str], list]:
    """``(columns, rows)`` of a table with one row per dict of ``items`` (the report's list at ``path``): the
    keys in ``first`` lead, every other key any item has follows, so keys added later are shown too."""
    keys = [k for k in first if any(k in it for it in items)]
    for it in items:
        keys += [k for k in it if k not in keys]
    rows = [[Num(it[k], f"{path}/{i}{pointer(k)}") if k in it else "" for k in keys] for i, it in enumerate(items)]
    return keys, rows


@dataclass
class _Section:
    title: str
    body: str
    anchor: str


@dataclass
class Page:
    """An HTML report under construction: a title, a verdict line, then sections in the order added."""

    title: str
    verdict: str = ""
    tone: str = "neutral"  # "good", "bad" or "neutral": the verdict line's colour
    sections: list[_Section] = field(default_factory=list)
    _plotly_written: bool = False

    def _add(self, title: str, body: str) -> None:
        self.sections.append(_Section(title, body, f"s{len(self.sections) + 1}"))

    def text(self, title: str, paragraphs: Sequence[str]) -> None:
        """A section of plain paragraphs (escaped)."""
        self._add(title, "".join(f"<p>{html.escape(p)}</p>" for p in paragraphs))

    def table(self, title: str, columns: Sequence[str], rows: Sequence[Sequence[Any]], note: str = "") -> None:
        """A table section; cells are :class:`Num`, :class:`Raw` or plain values. An empty ``rows`` says so."""
        if not rows:
            self._add(title, f"<p class='none'>none</p>{_note(note)}")
            return
        head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
        body = "".join("<tr>" + "".join(f"<td>{_cell(c)}</td>" for c in row) + "</tr>" for row in rows)
        self._add(title, f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>{_note(note)}")

    def records(self, title: str, items: Any, path: str, first: Sequence[str] = (), note: str = "") -> None:
        """A table of the report's list of dicts ``items`` at ``path`` (see :func:`records`)."""
        items = items if isinstance(items, list) else []
        if items and not all(isinstance(it, Mapping) for it in items):
            self.table(title, ["value"], [[Num(v, f"{path}/{i}")] for i, v in enumerate(items)], note)
            return
        columns, rows = records(items, path, first)
        self.table(title, columns, rows, note)

    def figure(self, title: str, fig: Any, note: str = "") -> None:
        """An interactive plotly figure; the first one also writes plotly's bundle into the page (offline)."""
        div = fig.to_html(
            full_html=False,
            include_plotlyjs=not self._plotly_written,
            config={"responsive": True, "displaylogo": False},
        )
        self._plotly_written = True
        self._add(title, f"<div class='plot'>{div}</div>{_note(note)}")

    def provenance(self, prov: Mapping[str, Any] | None, path: str, command: Sequence[str] | None = None) -> None:
        """Provenance: the report's block (inputs with their SHA-256, tool version, time, parameters) and the
        command line that made the page."""
        rows = flat_rows(prov or {}, path)
        argv = list(command) if command is not None else [Path(sys.argv[0]).name, *sys.argv[1:]]
        rows.append(["command line", shlex.join(str(a) for a in argv)])
        rows.append(["page written", now_utc()])
        self.table("Provenance", ["item", "value"], rows)

    def render(self) -> str:
        """The whole page as one HTML string."""
        toc = "".join(f"<li><a href='#{s.anchor}'>{html.escape(s.title)}</a></li>" for s in self.sections)
        body = "".join(
            f"<section id='{s.anchor}'><h2>{html.escape(s.title)}</h2>{s.body}</section>" for s in self.sections
        )
        import plotly

        foot = (
            f"ballbot-sysid {html.escape(tool_version())}; plots by plotly.js (plotly {plotly.__version__}), "
            "bundled in this file: it needs no network. " + html.escape(DECIMATION_NOTE)
        )
        return (
            "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<meta name='viewport' content='width=device-width, initial-scale=1'><title>{html.escape(self.title)}"
            f"</title><style>{_CSS}</style></head><body><header><h1>{html.escape(self.title)}</h1>"
            f"<p class='verdict {self.tone}' id='verdict'>{html.escape(self.verdict)}</p>"
            f"<nav><ol>{toc}</ol></nav></header>{body}<footer><p>{foot}</p></footer></body></html>\n"
        )

    def write(self, path: str | Path) -> Path:
        """Write the page to ``path`` (atomically); returns the path."""
        return write_atomic(path, self.render())


def _note(note: str) -> str:
    return f"<p class='note'>{html.escape(note)}</p>" if note else ""


_CSS = (
    "body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1200px;padding:0 1em;color:#222}"
    "h1{font-size:1.4em}h2{font-size:1.15em;border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}"
    ".verdict{font-size:1.2em;font-weight:600;padding:.6em .8em;border-radius:4px;background:#eee}"
    ".verdict.good{background:#e3f4e3;border-left:6px solid #2a8a2a}"
    ".verdict.bad{background:#fbe4e4;border-left:6px solid #c62828}"
    ".verdict.neutral{background:#fff5d6;border-left:6px solid #c9a000}"
    "table{border-collapse:collapse;font-size:.9em;margin:.4em 0}"
    "th,td{border:1px solid #ddd;padding:.25em .6em;text-align:left;vertical-align:top}"
    "th{background:#f4f4f4}.num{font-variant-numeric:tabular-nums;white-space:nowrap}"
    ".note{color:#555;font-size:.85em}.none{color:#777;font-style:italic}nav ol{columns:3;font-size:.9em}"
    "footer{margin-top:2em;color:#666;font-size:.8em}.plot{min-height:300px}"
)


def thin(x: np.ndarray, y: np.ndarray, max_points: int = PLOT_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` with at most about ``max_points`` points for display: the first, minimum, maximum and last
    sample of each of ``max_points / 4`` equal buckets (in sample order), so peaks and steps stay visible; NaN
    samples (gaps between segments) are kept."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = y.size
    if n <= max_points:
        return x, y
    buckets = max(max_points // 4, 1)
    edges = np.linspace(0, n, buckets + 1).astype(int)
    keep = []
    for a, b in zip(edges[:-1], edges[1:]):
        if b <= a:
            continue
        seg = y[a:b]
        finite = np.isfinite(seg)
        picks = [a, b - 1, *(a + np.flatnonzero(~finite))]  # NaN gaps (between segments) stay
        if finite.any():
            idx = np.flatnonzero(finite)
            picks += [a + int(idx[np.argmin(seg[idx])]), a + int(idx[np.argmax(seg[idx])])]
        keep.extend(picks)
    k = np.unique(np.asarray(keep))
    return x[k], y[k]


@dataclass
class Trace:
    """One line of a time-series panel: ``name`` (the legend), x and y arrays, a colour key of :data:`COLORS`
    (or a CSS colour), ``markers`` for measured samples drawn as dots."""

    name: str
    x: np.ndarray
    y: np.ndarray
    color: str = "other"
    markers: bool = False
    dash: str | None = None


@dataclass
class Panel:
    """One row of a time-series figure: its y-axis label and its traces."""

    ylabel: str
    traces: list[Trace]


def _scatter(tr: Trace, show_legend: bool):
    import plotly.graph_objects as go

    x, y = thin(tr.x, tr.y)
    color = COLORS.get(tr.color, tr.color)
    style = dict(mode="markers", marker={"size": 3, "color": color}) if tr.markers else dict(mode="lines")
    if not tr.markers:
        style["line"] = {"color": color, "width": 1.3, **({"dash": tr.dash} if tr.dash else {})}
    return go.Scatter(
        x=x.astype(np.float32),
        y=y.astype(np.float32),
        name=tr.name,
        legendgroup=tr.name,
        showlegend=show_legend,
        **style,
    )


def merged(spans: Sequence[tuple[float, float]]) -> list[tuple[float, float]]:
    """The union of (start, end) spans as sorted, non-overlapping spans (shading drawn once per instant)."""
    out: list[tuple[float, float]] = []
    for a, b in sorted((float(min(a, b)), float(max(a, b))) for a, b in spans):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def time_figure(
    panels: Sequence[Panel],
    xlabel: str = "t [s]",
    shade: Sequence[tuple[float, float]] = (),
    shade_label: str = "located mismatch",
    heldout_from: float | None = None,
    grey: Sequence[tuple[float, float]] = (),
    grey_label: str = "",
    height_per_panel: int = 230,
) -> Any:
    """A plotly figure of stacked panels sharing the x axis (zoom one, all follow).

    ``shade``: (start, end) windows drawn in orange on every panel (the located mismatch); ``grey``: other
    spans (e.g. torque off); ``heldout_from``: a dashed line where the held-out part begins."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    fig = make_subplots(rows=len(panels), cols=1, shared_xaxes=True, vertical_spacing=0.04)
    seen: set[str] = set()
    for row, panel in enumerate(panels, 1):
        for tr in panel.traces:
            fig.add_trace(_scatter(tr, tr.name not in seen), row=row, col=1)
            seen.add(tr.name)
        fig.update_yaxes(title_text=panel.ylabel, row=row, col=1)
    for spans, fill, label in ((shade, MISMATCH_FILL, shade_label), (grey, "rgba(128,128,128,0.18)", grey_label)):
        spans = merged(spans)
        for a, b in spans:
            fig.add_vrect(x0=a, x1=b, fillcolor=fill, line_width=0, layer="below", row="all", col=1)
        if spans and label:  # a legend entry for the shading
            fig.add_trace(
                go.Scatter(
                    x=[None],
                    y=[None],
                    mode="markers",
                    marker={"size": 12, "color": fill, "symbol": "square"},
                    name=label,
                    showlegend=True,
                ),
                row=1,
                col=1,
            )
    if heldout_from is not None:
        fig.add_vline(x=heldout_from, line_dash="dash", line_color="black", line_width=1, row="all", col=1)
        fig.add_annotation(
            x=heldout_from, y=1.0, yref="paper", text="held out →", showarrow=False, xanchor="left", yanchor="bottom"
        )
    fig.update_xaxes(title_text=xlabel, row=len(panels), col=1)
    fig.update_layout(
        template="plotly_white",
        height=90 + height_per_panel * len(panels),
        margin={"l": 70, "r": 20, "t": 40, "b": 50},
        legend={"orientation": "h", "y": 1.02, "yanchor": "bottom", "x": 0.0},
        hovermode="x unified",
    )
    return fig


def xy_figure(traces: Sequence[Trace], xlabel: str, ylabel: str, log_y: bool = False, height: int = 380) -> Any:
    """A plotly figure of one panel of lines (spectra, friction curves)."""
    import plotly.graph_objects as go

    fig = go.Figure([_scatter(tr, True) for tr in traces])
    fig.update_layout(
        template="plotly_white",
        height=height,
        margin={"l": 70, "r": 20, "t": 30, "b": 50},
        xaxis_title=xlabel,
        yaxis_title=ylabel,
        legend={"orientation": "h", "y": 1.02, "yanchor": "bottom", "x": 0.0},
    )
    if log_y:
        fig.update_yaxes(type="log")
    return fig


def param_rows(params: Mapping[str, Any], path: str) -> list[list[Any]]:
    """Rows ``[name, value, units, 95 % interval, std]`` of a parameter block ``{name: {value, units, ci95,
    std}}`` (or ``{name: value}``), each number tagged with its pointer under ``path``."""
    rows = []
    for name, p in params.items():
        here = f"{path}{pointer(name)}"
        if isinstance(p, Mapping):
            rows.append(
                [
                    name,
                    Num(p.get("value"), f"{here}/value"),
                    p.get("units", ""),
                    Num(p["ci95"], f"{here}/ci95") if "ci95" in p else "–",
                    Num(p["std"], f"{here}/std") if "std" in p else "–",
                ]
            )
        else:
            rows.append([name, Num(p, here), "", "–", "–"])
    return rows


PARAM_COLUMNS = ["parameter", "value", "units", "95 % interval", "std"]
