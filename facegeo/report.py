"""A self-contained HTML report of a workflow run.

`write_report` writes one HTML file with no external references: the figures are embedded
as base64 PNG data URIs and the style is inline. It opens with the headline numbers (one row
per recognition method: rank-1 rate, EER, verification rate at the target FAR and the counts
behind them), then the config used, then the figures with their captions.
"""

from __future__ import annotations

import base64
import html
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from facegeo import __version__
from facegeo._atomic import write_text
from facegeo.errors import ReportError

#: Columns of the headline table, in order, with their headings; the VR column is found by
#: prefix (``vr_at_far_<target>``).
COUNT_COLUMNS = (("n_gallery", "gallery"), ("n_probes", "probes"), ("n_pairs", "pairs"),
                 ("n_genuine", "genuine pairs"), ("n_impostor", "impostor pairs"))

_STYLE = """
body { font-family: sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em;
       color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #bbb; padding: 0.3em 0.7em; text-align: right; }
th { background: #eee; } td.name { text-align: left; font-weight: bold; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 0.85em; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; }
"""


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.4f}"
    if value is None:
        return "–"
    return html.escape(str(value))


def headline_rows(summary: Mapping[str, Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """Headings and formatted rows of the headline table (one row per method).

    Parameters
    ----------
    summary : mapping of method name to its metrics (``rank1``, ``eer``,
        ``vr_at_far_<target>``, counts)
    """
    if not summary:
        raise ReportError("report: summary has no methods")
    vr_keys = sorted({k for m in summary.values() for k in m if k.startswith("vr_at_far_")})
    heads = ["method", "rank-1", "EER"] + [f"VR at FAR {k[len('vr_at_far_'):]}" for k in vr_keys]
    keys = ["rank1", "eer", *vr_keys]
    counts = [(k, h) for k, h in COUNT_COLUMNS if any(k in m for m in summary.values())]
    heads += [h for _, h in counts]
    keys += [k for k, _ in counts]
    rows = []
    for name, metrics in summary.items():
        if not isinstance(metrics, Mapping):
            raise ReportError(f"report: summary entry {name!r} is not a mapping")
        rows.append([html.escape(str(name))] + [_fmt(metrics.get(k)) for k in keys])
    return heads, rows


def _figure_items(figures) -> list[tuple[Path, str]]:
    if figures is None:
        return []
    if isinstance(figures, Mapping):
        items = [(Path(p), str(c)) for c, p in figures.items()]
    else:
        items = []
        for f in figures:
            if isinstance(f, (str, os.PathLike)):
                items.append((Path(f), Path(f).stem.replace("_", " ")))
            else:
                p, c = f
                items.append((Path(p), str(c)))
    for p, _ in items:
        if p.suffix.lower() != ".png":
            raise ReportError(f"report: figure {p} is not a PNG file")
        if not p.is_file():
            raise ReportError(f"report: figure {p} does not exist")
    return items


def render_report(summary: Mapping[str, Mapping[str, Any]], config: Mapping[str, Any],
                  figures=None, title: str = "facegeo recognition report",
                  notes: Sequence[str] = ()) -> str:
    """The report as an HTML string (see `write_report`)."""
    import yaml

    heads, rows = headline_rows(summary)
    parts = ["<!DOCTYPE html>", "<html lang=\"en\"><head><meta charset=\"utf-8\">",
             f"<title>{html.escape(title)}</title>", f"<style>{_STYLE}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>",
             f"<p>facegeo {html.escape(__version__)}. Distances are dissimilarities; rank-1 "
             "and VR are fractions (higher is better), EER a fraction (lower is better).</p>",
             "<h2>Headline numbers</h2>", "<table id=\"headline\"><tr>"
             + "".join(f"<th>{html.escape(h)}</th>" for h in heads) + "</tr>"]
    for row in rows:
        parts.append("<tr><td class=\"name\">" + row[0] + "</td>"
                     + "".join(f"<td>{c}</td>" for c in row[1:]) + "</tr>")
    parts.append("</table>")
    for note in notes:
        parts.append(f"<p>{html.escape(note)}</p>")
    cfg = yaml.safe_dump(json.loads(json.dumps(dict(config), default=str)), sort_keys=False)
    parts += ["<h2>Config used</h2>", f"<pre id=\"config\">{html.escape(cfg)}</pre>"]
    items = _figure_items(figures)
    if items:
        parts.append("<h2>Figures</h2>")
    for path, caption in items:
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        parts.append(f"<figure><img alt=\"{html.escape(caption)}\" "
                     f"src=\"data:image/png;base64,{data}\">"
                     f"<figcaption>{html.escape(caption)}</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def write_report(path: str | os.PathLike, summary: Mapping[str, Mapping[str, Any]],
                 config: Mapping[str, Any], figures=None, title: str = "facegeo recognition report",
                 notes: Sequence[str] = ()) -> Path:
    """Write a self-contained HTML report, atomically.

    Parameters
    ----------
    path : path-like
        Destination ``.html`` file.
    summary : mapping
        ``{method: {"rank1": .., "eer": .., "vr_at_far_0.001": .., "n_gallery": .., ...}}``,
        as in ``results/recognition/summary.json``.
    config : mapping
        The config the run used (shown as YAML).
    figures : mapping of caption to PNG path, or sequence of PNG paths or (path, caption)
        Embedded as base64 data URIs, in order.
    title : str
    notes : sequence of str
        Paragraphs placed under the headline table.

    Returns
    -------
    Path
    """
    text = render_report(summary, config, figures, title, notes)
    path = Path(path)
    write_text(path, text)
    return path
