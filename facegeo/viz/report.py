"""A self-contained HTML report of a workflow run, written for a researcher.

`write_report` writes one HTML file with no external references: figures are embedded as
base64 PNG data URIs, plotly.js (for the interactive 3D views) and the style are inline, and
nothing is fetched when it opens. In order, it holds

1. **Results**: one table with a row per recognition method (rank-1, EER, verification rate
   at the target FAR and the counts behind them), then rank-1 per probe expression;
2. **Faces in 3D**: interactive views (`facegeo.viz.view3d`): a scan with its level curves, a
   geodesic with a slider over ``t``, a Karcher mean beside its samples;
3. **Figures**: the static figures with their captions;
4. **What failed**: the rejected scans (``results/rejected.csv``) and the levels used per scan
   (``results/levels.csv``, or the curve stores' per-level ``valid`` masks);
5. **What it cost**: time per workflow rule from the rules' ``benchmark:`` files (jobs, sum,
   median per job, CPU time, peak memory);
6. **Provenance**: facegeo version and git commit, Python and key package versions, the
   config's hash and a digest of the input scans (their SHA-256 are in a table file beside the
   report);
7. **Config** (collapsed).

Every section but the first is optional, so a report can be made of any run, also of runs
made before a section existed. The readers (`read_benchmarks`, `read_rejected`,
`read_levels`, `levels_table`, `expression_table`) turn a run's files into the tables.
"""

from __future__ import annotations

import base64
import html
import json
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from facegeo import __version__
from facegeo.core.atomic import write_text
from facegeo.core.errors import ReportError
from facegeo.workflow.provenance import PROVENANCE_KEY

#: Columns of the headline table, in order, with their headings; the VR column is found by
#: prefix (``vr_at_far_<target>``).
COUNT_COLUMNS = (("n_gallery", "gallery"), ("n_probes", "probes"), ("n_pairs", "pairs"),
                 ("n_genuine", "genuine"), ("n_impostor", "impostor"))

#: Rates with the rejected scans counted as errors, where summary.json has them.
REJECTION_COLUMNS = (("failure_to_acquire", "FTA"),
                     ("rank1_rejected_as_misses", "rank-1 (FTA = miss)"))

#: Columns of results/rejected.csv.
REJECTED_COLUMNS = ("scan_id", "step", "reason")

_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1200px; margin: 1.5em auto;
       padding: 0 1em; color: #222; line-height: 1.4; }
h1 { margin-bottom: 0.2em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em;
                                   margin-top: 1.8em; }
.meta { color: #555; font-size: 0.92em; margin-top: 0; }
nav { font-size: 0.92em; margin: 0.8em 0 1.2em; } nav a { margin-right: 1em; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.93em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eee; } td.name, th:first-child { text-align: left; }
td.name { font-weight: bold; }
table.text td, table.text th { text-align: left; } .total { font-weight: bold; }
td.best { background: #e3f1e3; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 0.85em; }
.figures { display: grid; grid-template-columns: repeat(auto-fill, minmax(460px, 1fr));
           gap: 0 1.5em; align-items: start; }
figure { margin: 1em 0; } figure.wide { grid-column: 1 / -1; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption, .caption { font-size: 0.9em; color: #444; }
.view3d { width: 100%; border: 1px solid #ddd; }
details summary { cursor: pointer; font-weight: bold; }
.note { color: #555; font-size: 0.92em; } .warn { color: #a33; }
.bar { display: inline-block; height: 0.7em; background: #7a9cc6; vertical-align: middle; }
"""


_CAPTION_FIELD = re.compile(r"\{\{\s*snakemake\.wildcards\.(\w+)\s*\}\}")


def read_caption(path: str | os.PathLike, wildcards: Mapping[str, str] | None = None) -> str:
    """A figure's caption from its caption file (``workflow/report/<figure>.rst``, the text
    Snakemake's own report shows), as one line of plain text.

    The file's ``{{ snakemake.wildcards.NAME }}`` fields are filled from `wildcards`; any
    other template markup is an error, so that both reports show the same words.

    Raises
    ------
    ReportError
        The file cannot be read, names a wildcard that `wildcards` lacks, or holds other
        template markup.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ReportError(f"{path}: cannot read the caption: {exc}") from None
    values = dict(wildcards or {})

    def fill(match: re.Match) -> str:
        name = match.group(1)
        if name not in values:
            raise ReportError(f"{path}: the caption names wildcard {name!r}, not given")
        return str(values[name])

    text = _CAPTION_FIELD.sub(fill, text)
    if "{{" in text or "{%" in text:
        raise ReportError(f"{path}: template markup other than "
                          "{{ snakemake.wildcards.NAME }} in a caption")
    return " ".join(text.split())


def _fmt(value: Any, digits: int = 4) -> str:
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return "–" if not np.isfinite(value) else f"{float(value):.{digits}f}"
    if value is None:
        return "–"
    return html.escape(str(value))


def _methods(summary: Mapping[str, Any]) -> dict[str, Mapping[str, Any]]:
    """The per-method entries of summary.json (its provenance record left out)."""
    return {k: v for k, v in summary.items() if k != PROVENANCE_KEY}


def headline_rows(summary: Mapping[str, Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """Headings and formatted rows of the headline table (one row per method).

    Parameters
    ----------
    summary : mapping of method name to its metrics (``rank1``, ``eer``,
        ``vr_at_far_<target>``, counts); a ``provenance`` entry is skipped.
    """
    summary = _methods(summary)
    if not summary:
        raise ReportError("report: summary has no methods")
    for name, metrics in summary.items():
        if not isinstance(metrics, Mapping):
            raise ReportError(f"report: summary entry {name!r} is not a mapping")
    vr_keys = sorted({k for m in summary.values() for k in m
                      if re.fullmatch(r"vr_at_far_[0-9.eE+-]+", k)})
    heads = ["method", "rank-1", "EER"] + [f"VR at FAR {k[len('vr_at_far_'):]}" for k in vr_keys]
    keys = ["rank1", "eer", *vr_keys]
    extra = [(k, h) for k, h in REJECTION_COLUMNS if any(k in m for m in summary.values())]
    heads += [h for _, h in extra]
    keys += [k for k, _ in extra]
    counts = [(k, h) for k, h in COUNT_COLUMNS if any(k in m for m in summary.values())]
    heads += [h for _, h in counts]
    keys += [k for k, _ in counts]
    rows = []
    for name, metrics in summary.items():
        rows.append([html.escape(str(name))] + [_fmt(metrics.get(k)) for k in keys])
    return heads, rows


# --------------------------------------------------------------------------- readers


def _probe_counts(ranks: pd.DataFrame, scans: pd.DataFrame) -> pd.DataFrame:
    """Probes and rank-1 hits per (method, expression) from ranks.csv and the scan table."""
    for name, frame, cols in (("ranks", ranks, ("method", "scan_id", "rank")),
                              ("scans", scans, ("scan_id", "expression"))):
        missing = [c for c in cols if c not in frame.columns]
        if missing:
            raise ReportError(f"rank-1 by expression: {name} lacks columns {missing}")
    expression = dict(zip(scans["scan_id"].astype(str), scans["expression"].astype(str)))
    ids = ranks["scan_id"].astype(str)
    unknown = sorted(set(ids) - set(expression))
    if unknown:
        raise ReportError(f"rank-1 by expression: probe {unknown[0]!r} is not in the scan "
                          "table")
    table = pd.DataFrame({"method": ranks["method"].astype(str).to_numpy(),
                          "expression": ids.map(expression).to_numpy(),
                          "hit": ranks["rank"].to_numpy() == 1})
    return table.groupby(["method", "expression"], sort=False)["hit"].agg(["size", "mean"])


def expression_table(summary: Mapping[str, Any], ranks: pd.DataFrame | None = None,
                     scans: pd.DataFrame | None = None) -> pd.DataFrame | None:
    """Rank-1 per probe expression and method.

    Taken from the methods' ``rank1_by_expression`` in summary.json (expression -> rate, as
    `facegeo.eval.recognition.rank1_by_expression` gives) where present, else computed from
    ranks.csv and the scan table; the probe counts come from ranks.csv when it is given.

    Parameters
    ----------
    summary : mapping
        summary.json.
    ranks : DataFrame, optional
        ranks.csv: ``method``, ``scan_id``, ``rank``.
    scans : DataFrame, optional
        The scan table: ``scan_id``, ``expression``.

    Returns
    -------
    DataFrame or None
        Columns ``method``, ``expression``, ``rank1``, ``n_probes`` (NA where unknown); None
        when neither source gives anything.

    Raises
    ------
    ReportError
        If ranks.csv or the scan table lacks a column, or a probe is not in the scan table.
    """
    counts = _probe_counts(ranks, scans) if ranks is not None and scans is not None else None
    rows = []
    for method, metrics in _methods(summary).items():
        given = metrics.get("rank1_by_expression") if isinstance(metrics, Mapping) else None
        if isinstance(given, Mapping) and given:
            for expr, value in given.items():
                n = None
                if counts is not None and (str(method), str(expr)) in counts.index:
                    n = int(counts.loc[(str(method), str(expr)), "size"])
                rows.append((method, str(expr), float(value), n))
        elif counts is not None and str(method) in counts.index.get_level_values(0):
            order = list(dict.fromkeys(scans["expression"].astype(str)))
            mine = counts.loc[str(method)]
            for expr in order:
                if expr in mine.index:
                    rows.append((method, expr, float(mine.loc[expr, "mean"]),
                                 int(mine.loc[expr, "size"])))
    if not rows:
        return None
    out = pd.DataFrame(rows, columns=["method", "expression", "rank1", "n_probes"])
    out["n_probes"] = out["n_probes"].astype("Int64")
    return out


def read_rejected(path: str | os.PathLike) -> pd.DataFrame | None:
    """results/rejected.csv (``scan_id, step, reason``), or None where the file is absent.

    Raises
    ------
    ReportError
        If the file exists but lacks a column.
    """
    path = Path(path)
    if not path.is_file():
        return None
    try:
        table = pd.read_csv(path, dtype=str, keep_default_na=False)
    except pd.errors.EmptyDataError:
        return pd.DataFrame(columns=list(REJECTED_COLUMNS))
    except (OSError, pd.errors.ParserError) as exc:
        raise ReportError(f"{path}: cannot read the rejected scans: {exc}") from None
    missing = [c for c in REJECTED_COLUMNS if c not in table.columns]
    if missing:
        raise ReportError(f"{path}: missing columns {missing} (expected {list(REJECTED_COLUMNS)})")
    return table


def levels_table(faces: Sequence) -> pd.DataFrame | None:
    """Levels used per scan, from each face's per-level ``valid`` mask.

    Parameters
    ----------
    faces : sequence of Face
        With ``attrs["scan_id"]``, ``levels`` and optionally ``valid`` (K,) bool.

    Returns
    -------
    DataFrame or None
        ``scan_id``, ``levels_used``, ``levels_total``, ``missing`` (the unused levels, mm, as
        text); None when no face carries a mask (runs made before masks existed: every level
        was used, or the scan failed).
    """
    rows, any_mask = [], False
    for k, face in enumerate(faces):
        total = len(face.levels)
        valid = getattr(face, "valid", None)
        if valid is None:
            mask = np.ones(total, dtype=bool)
        else:
            any_mask = True
            mask = np.asarray(valid, dtype=bool)
        missing = ", ".join(f"{x:g}" for x in np.asarray(face.levels)[~mask])
        rows.append((str(face.attrs.get("scan_id", k)), int(mask.sum()), total, missing))
    if not any_mask:
        return None
    return pd.DataFrame(rows, columns=["scan_id", "levels_used", "levels_total", "missing"])


#: Columns of results/levels.csv (written by the workflow's `accepted` step).
LEVELS_COLUMNS = ("scan_id", "n_levels", "valid_levels")


def read_levels(path: str | os.PathLike) -> pd.DataFrame | None:
    """results/levels.csv as the levels-used table of `levels_table`, or None if absent.

    The file has ``scan_id, n_levels, valid_levels`` and optionally ``valid_up_to_mm``,
    ``missing_reason``; the result has ``scan_id, levels_used, levels_total, missing`` (the
    reason the first missing level is missing).

    Raises
    ------
    ReportError
        If the file exists but lacks a column or holds non-integer counts.
    """
    path = Path(path)
    if not path.is_file():
        return None
    try:
        table = pd.read_csv(path, dtype={"scan_id": str}, keep_default_na=False)
    except pd.errors.EmptyDataError:
        return pd.DataFrame(columns=["scan_id", "levels_used", "levels_total", "missing"])
    except (OSError, pd.errors.ParserError) as exc:
        raise ReportError(f"{path}: cannot read the levels per scan: {exc}") from None
    missing = [c for c in LEVELS_COLUMNS if c not in table.columns]
    if missing:
        raise ReportError(f"{path}: missing columns {missing} (expected {list(LEVELS_COLUMNS)})")
    try:
        used = table["valid_levels"].astype(int)
        total = table["n_levels"].astype(int)
    except (ValueError, TypeError):
        raise ReportError(f"{path}: n_levels and valid_levels must be integers") from None
    reason = table["missing_reason"].astype(str) if "missing_reason" in table.columns else ""
    return pd.DataFrame({"scan_id": table["scan_id"].astype(str), "levels_used": used,
                         "levels_total": total,
                         "missing": np.where(used < total, reason, "")})


def _pattern_regex(pattern: str) -> re.Pattern:
    out, pos = [], 0
    for m in re.finditer(r"\{([^{}]+)\}", pattern):
        out.append(re.escape(pattern[pos:m.start()]))
        out.append(r".+?")
        pos = m.end()
    out.append(re.escape(pattern[pos:]))
    return re.compile("".join(out) + r"\Z")


def read_benchmarks(folder: str | os.PathLike, patterns: Mapping[str, str] | None = None,
                    root: str | os.PathLike | None = None) -> pd.DataFrame | None:
    """Every job's benchmark record under `folder` (Snakemake ``benchmark:`` TSV files).

    Parameters
    ----------
    folder : path-like
        The ``benchmarks`` folder of a run.
    patterns : mapping of rule name to benchmark path pattern, optional
        E.g. ``{"preprocess": "benchmarks/preprocess/{scan}.tsv"}`` (relative to `root`): a
        file is credited to the rule whose pattern matches it (the most literal characters
        win). Without patterns, or for a file that none matches, the rule is the file's folder
        below `folder` (or its stem for files directly in it).
    root : path-like, optional
        What the patterns are relative to (default: `folder`'s parent).

    Returns
    -------
    DataFrame or None
        ``rule``, ``job`` (path below `folder`), ``s`` (wall seconds), ``cpu_time`` (s),
        ``max_rss`` (MB), one row per job (the last repeat of a repeated benchmark); None when
        there are no benchmark files.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return None
    root = Path(root) if root is not None else folder.parent
    compiled = sorted(((len(re.sub(r"\{[^{}]+\}", "", p)), name, _pattern_regex(p))
                       for name, p in (patterns or {}).items() if p), reverse=True)
    rows = []
    for path in sorted(folder.rglob("*.tsv")):
        rel = path.relative_to(folder)
        try:
            table = pd.read_csv(path, sep="\t")
        except (pd.errors.EmptyDataError, pd.errors.ParserError, OSError):
            continue
        if "s" not in table.columns or table.empty:
            continue
        last = table.iloc[-1]
        try:
            key = path.relative_to(root).as_posix()
        except ValueError:
            key = path.as_posix()
        rule = next((name for _, name, rx in compiled if rx.match(key)), None)
        if rule is None:
            rule = rel.parent.as_posix() if rel.parent != Path(".") else rel.stem
        rows.append((rule, rel.as_posix(), float(last["s"]),
                     float(last["cpu_time"]) if "cpu_time" in table.columns else np.nan,
                     float(pd.to_numeric(last.get("max_rss", np.nan), errors="coerce"))))
    if not rows:
        return None
    return pd.DataFrame(rows, columns=["rule", "job", "s", "cpu_time", "max_rss"])


def timing_table(jobs: pd.DataFrame) -> pd.DataFrame:
    """Per rule: ``jobs``, ``total_s``, ``median_s``, ``max_s``, ``cpu_s``, ``max_rss_mb``,
    ``share`` (of the summed wall time), largest total first."""
    g = jobs.groupby("rule", sort=False)
    out = pd.DataFrame({"jobs": g.size(), "total_s": g["s"].sum(), "median_s": g["s"].median(),
                        "max_s": g["s"].max(), "cpu_s": g["cpu_time"].sum(min_count=1),
                        "max_rss_mb": g["max_rss"].max()})
    total = float(out["total_s"].sum())
    out["share"] = out["total_s"] / total if total > 0 else 0.0
    return out.sort_values(["total_s", "jobs"], ascending=[False, False],
                           kind="stable").reset_index()


# --------------------------------------------------------------------------- sections


def _table(heads: Sequence[str], rows: Sequence[Sequence[str]], table_id: str | None = None,
           name_columns: int = 1, cls: str | None = None) -> str:
    ident = f' id="{table_id}"' if table_id else ""
    if cls:
        ident += f' class="{cls}"'
    out = [f"<table{ident}><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in heads)
           + "</tr>"]
    for row in rows:
        cells = []
        for j, c in enumerate(row):
            cls = ' class="name"' if j < name_columns else ""
            cells.append(f"<td{cls}>{c}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "".join(out)


def _expression_section(table: pd.DataFrame) -> str:
    methods = list(dict.fromkeys(table["method"]))
    exprs = list(dict.fromkeys(table["expression"]))
    cell = {(r.method, r.expression): r for r in table.itertuples(index=False)}
    rows = []
    for e in exprs:
        row = [html.escape(e)]
        for m in methods:
            r = cell.get((m, e))
            if r is None:
                row.append("–")
                continue
            text = f"{r.rank1:.3f}"
            if not pd.isna(r.n_probes):
                hits = int(round(r.rank1 * int(r.n_probes)))
                text += f' <span class="note">({hits}/{int(r.n_probes)})</span>'
            row.append(text)
        rows.append(row)
    worst = table.groupby("expression", sort=False)["rank1"].mean().sort_values()
    note = ""
    if len(worst) > 1 and worst.iloc[0] < worst.iloc[-1]:
        note = (f'<p class="note">Hardest expression (mean rank-1 over methods): '
                f"<b>{html.escape(str(worst.index[0]))}</b> ({worst.iloc[0]:.3f}); easiest: "
                f"{html.escape(str(worst.index[-1]))} ({worst.iloc[-1]:.3f}).</p>")
    return ("<h3>Rank-1 by probe expression</h3>"
            '<p class="note">Fraction of each expression\'s probes identified at rank 1 '
            "(in brackets: probes at rank 1 / probes).</p>"
            + _table(["probe expression", *methods], rows, "by-expression") + note)


#: The protocol groups of summary.json (`facegeo.eval.recognition.rates_by_group`) shown in
#: the report: key, heading, what a label means.
GROUP_SECTIONS = (("by_yaw", "Rank-1 by head turn", "|yaw| of the probe, degrees"),
                  ("by_mouth", "Rank-1 by mouth", "the probe's mouth"))


def _group_sections(summary: Mapping[str, Any]) -> str:
    """Rank-1 (and failure to acquire) per yaw bin and per mouth state, where summary.json
    has them; an empty string otherwise."""
    methods = {m: v for m, v in _methods(summary).items() if isinstance(v, Mapping)}
    out = []
    for key, heading, meaning in GROUP_SECTIONS:
        have = {m: v[key] for m, v in methods.items() if isinstance(v.get(key), Mapping)}
        if not have:
            continue
        labels = list(dict.fromkeys(label for table in have.values() for label in table))
        rows = []
        for label in labels:
            first = next(t[label] for t in have.values() if label in t)
            row = [html.escape(str(label)), _fmt(first.get("n_probes")),
                   _fmt(first.get("failure_to_acquire"), 3)]
            for table in have.values():
                cell = table.get(label)
                row.append("–" if cell is None else
                           f'{_fmt(cell.get("rank1"), 3)} <span class="note">'
                           f'({_fmt(cell.get("rank1_rejected_as_misses"), 3)})</span>')
            rows.append(row)
        out.append(f"<h3>{html.escape(heading)}</h3>"
                   f'<p class="note">Rank-1 of the probes in each group ({html.escape(meaning)}'
                   "), over the accepted probes; in brackets with the rejected probes counted "
                   "as misses. FTA: the group's scans rejected before recognition.</p>"
                   + _table([key[3:], "probes", "FTA", *have], rows, key.replace("_", "-")))
    return "".join(out)


def _failed_section(rejected: pd.DataFrame | None, levels: pd.DataFrame | None,
                    n_scans: int | None) -> str:
    parts = ['<h2 id="failed">What failed</h2>', "<h3>Rejected scans</h3>"]
    if rejected is None:
        parts.append('<p class="note">This run records no rejections (it has no '
                     "<code>results/rejected.csv</code>): every scan of the data set went "
                     "through, or the run stopped at the first failure.</p>")
    elif rejected.empty:
        parts.append("<p>No scan was rejected.</p>")
    else:
        of = f" of {n_scans}" if n_scans is not None else ""
        by_step = rejected.groupby("step", sort=False).size()
        steps = ", ".join(f"{html.escape(str(s))}: {n}" for s, n in by_step.items())
        parts.append(f"<p><b>{len(rejected)}</b> scan(s){of} rejected ({steps}).</p>")
        parts.append(_table(["scan", "step", "reason"],
                            [[html.escape(str(r.scan_id)), html.escape(str(r.step)),
                              html.escape(str(r.reason))]
                             for r in rejected.itertuples(index=False)], "rejected", cls="text"))
    parts.append("<h3>Levels used per scan</h3>")
    if levels is None:
        parts.append('<p class="note">The curve stores carry no per-level mask: every '
                     "scan that went through has all its levels.</p>")
    else:
        short = levels[levels["levels_used"] < levels["levels_total"]]
        total = int(levels["levels_total"].max()) if len(levels) else 0
        parts.append(f"<p>{len(levels) - len(short)} of {len(levels)} scans use all {total} "
                     f"levels; {len(short)} use fewer.</p>")
        if len(short):
            parts.append(_table(["scan", "levels used", "missing levels"],
                                [[html.escape(str(r.scan_id)),
                                  html.escape(f"{r.levels_used} / {r.levels_total}"),
                                  html.escape(str(r.missing))]
                                 for r in short.itertuples(index=False)], "levels", cls="text"))
    return "".join(parts)


def _cost_section(timings: pd.DataFrame) -> str:
    table = timing_table(timings)
    rows = []
    for r in table.itertuples(index=False):
        bar = f'<span class="bar" style="width:{max(1, round(120 * r.share))}px"></span>'
        rows.append([html.escape(str(r.rule)), str(int(r.jobs)), f"{r.total_s:.1f}",
                     f"{r.median_s:.2f}", f"{r.max_s:.2f}",
                     "–" if pd.isna(r.cpu_s) else f"{r.cpu_s:.1f}",
                     "–" if pd.isna(r.max_rss_mb) else f"{r.max_rss_mb:.0f}",
                     f"{100 * r.share:.1f}% {bar}"])
    rows.append(['<span class="total">all rules</span>', str(int(table["jobs"].sum())),
                 f"{table['total_s'].sum():.1f}", "", "",
                 f"{table['cpu_s'].sum(min_count=1):.1f}" if table["cpu_s"].notna().any()
                 else "–", f"{table['max_rss_mb'].max():.0f}"
                 if table["max_rss_mb"].notna().any() else "–", "100%"])
    top = table.iloc[0]
    return ('<h2 id="cost">What it cost</h2>'
            f"<p>{int(table['jobs'].sum())} jobs took {table['total_s'].sum():.0f} s of summed "
            f"wall time; the largest share went to <b>{html.escape(str(top['rule']))}</b> "
            f"({100 * top['share']:.0f}%, {int(top['jobs'])} jobs, median "
            f"{top['median_s']:.2f} s a job).</p>"
            '<p class="note">From the rules\' <code>benchmark:</code> files '
            "(<code>benchmarks/**.tsv</code>): wall seconds per job, summed and as the median "
            "job; CPU seconds summed; peak resident memory of any job. Jobs ran in parallel, "
            "so the run's own wall time is shorter than the sum. The report's own job is not "
            "counted (it is still running).</p>"
            + _table(["rule", "jobs", "total s", "median s / job", "max s / job", "CPU s",
                      "peak MB", "share of total"], rows, "cost"))


def _provenance_section(record: Mapping[str, Any], inputs_table: str | None,
                        inputs_note: str | None) -> str:
    git = record.get("git") or {}
    commit = git.get("commit") if isinstance(git, Mapping) else None
    commit_text = "not a git work tree" if not commit else \
        html.escape(commit) + (" (uncommitted changes)" if git.get("dirty") else "")
    rows = [["facegeo", html.escape(str(record.get("facegeo_version", "–")))],
            ["git commit", commit_text],
            ["Python", html.escape(f"{record.get('python', '–')} "
                                   f"({record.get('implementation', '')})")],
            ["platform", html.escape(str(record.get("platform", "–")))]]
    for name, version in (record.get("packages") or {}).items():
        rows.append([html.escape(name), html.escape(str(version))])
    if "config_sha256" in record:
        rows.append(["config sha256", f"<code>{html.escape(record['config_sha256'])}</code>"])
    if "inputs_sha256" in record:
        rows.append(["input scans", f"{html.escape(str(record.get('n_inputs', '?')))}; digest "
                     "of their sha256 "
                     f"<code>{html.escape(record['inputs_sha256'])}</code>"])
    if inputs_table:
        rows.append(["per-scan sha256", f"<code>{html.escape(inputs_table)}</code> "
                     "(beside this report)"])
    out = ['<h2 id="provenance">Provenance</h2>',
           '<p class="note">What produced this run. The same config hash and input digest '
           "with the same package versions (the project's <code>requirements.lock</code>) "
           "give the same bytes.</p>",
           _table(["what", "value"], rows, "provenance", cls="text")]
    if inputs_note:
        out.append(f'<p class="warn">{html.escape(inputs_note)}</p>')
    return "".join(out)


def _png_size(data: bytes, path: Path) -> tuple[int, int]:
    """Width and height (px) from a PNG's IHDR chunk."""
    if data[:8] != b"\x89PNG\r\n\x1a\n" or len(data) < 24:
        raise ReportError(f"report: figure {path} is not a PNG file")
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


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


def render_report(summary: Mapping[str, Any], config: Mapping[str, Any], figures=None,
                  title: str = "facegeo recognition report", notes: Sequence[str] = (), *,
                  by_expression: pd.DataFrame | None = None,
                  views: Sequence[tuple[str, str, Mapping[str, Any]]] = (),
                  rejected: pd.DataFrame | None = None, levels: pd.DataFrame | None = None,
                  timings: pd.DataFrame | None = None,
                  provenance: Mapping[str, Any] | None = None,
                  inputs_table: str | None = None, inputs_note: str | None = None,
                  run: Mapping[str, Any] | None = None) -> str:
    """The report as an HTML string (see `write_report` for the parameters)."""
    import yaml

    from facegeo.viz import view3d

    heads, rows = headline_rows(summary)
    if provenance is None and isinstance(summary.get(PROVENANCE_KEY), Mapping):
        provenance = summary[PROVENANCE_KEY]
    meta = [f"facegeo {html.escape(__version__)}"]
    git = (provenance or {}).get("git") or {}
    if isinstance(git, Mapping) and git.get("commit"):
        meta.append(f"commit {html.escape(git['commit'][:12])}"
                    + ("+" if git.get("dirty") else ""))
    if run:
        meta.append(html.escape(", ".join(f"{v} {k}" for k, v in run.items())))
    if provenance and provenance.get("config_sha256"):
        meta.append(f"config {html.escape(provenance['config_sha256'][:12])}")
    sections = [("results", "Results")]
    if views:
        sections.append(("faces", "Faces in 3D"))
    items = _figure_items(figures)
    if items:
        sections.append(("figures", "Figures"))
    sections.append(("failed", "What failed"))
    if timings is not None and len(timings):
        sections.append(("cost", "What it cost"))
    if provenance:
        sections.append(("provenance", "Provenance"))
    sections.append(("config", "Config"))
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             '<meta name="viewport" content="width=device-width, initial-scale=1">',
             f"<title>{html.escape(title)}</title>", f"<style>{_STYLE}</style>"]
    if views:
        parts.append(view3d.plotly_js())
    parts += ["</head><body>", f"<h1>{html.escape(title)}</h1>",
              f'<p class="meta">{" · ".join(meta)}</p>',
              "<nav>" + "".join(f'<a href="#{i}">{html.escape(t)}</a>' for i, t in sections)
              + "</nav>",
              '<h2 id="results">Results</h2>',
              '<p class="note">Rank-1 and VR are fractions (higher is better), EER a fraction '
              "(lower is better); distances are dissimilarities. Identification: one gallery "
              "scan per subject, every other scan a probe; verification: all pairs. FTA: "
              "failure to acquire, the share of scans rejected before recognition; "
              "rank-1 (FTA = miss) counts their probes as misses.</p>",
              _table(heads, rows, "headline")]
    for note in notes:
        parts.append(f"<p>{html.escape(note)}</p>")
    if by_expression is not None and len(by_expression):
        parts.append(_expression_section(by_expression))
    parts.append(_group_sections(summary))
    if views:
        parts.append('<h2 id="faces">Faces in 3D</h2><p class="note">Drag to turn, scroll to '
                     "zoom, double-click to reset; the slider moves along the geodesic.</p>")
        for k, (heading, caption, figure) in enumerate(views):
            parts.append(f"<h3>{html.escape(heading)}</h3>")
            parts.append(view3d.view_html(figure, f"view{k}"))
            if caption:
                parts.append(f'<p class="caption">{html.escape(caption)}</p>')
    if items:
        parts.append('<h2 id="figures">Figures</h2><div class="figures">')
    for path, caption in items:
        raw = path.read_bytes()
        width, height = _png_size(raw, path)
        wide = ' class="wide"' if width > 2 * height else ""
        data = base64.b64encode(raw).decode("ascii")
        parts.append(f"<figure{wide}><img alt=\"{html.escape(caption)}\" "
                     f"src=\"data:image/png;base64,{data}\">"
                     f"<figcaption>{html.escape(caption)}</figcaption></figure>")
    if items:
        parts.append("</div>")
    n_scans = int(run["scans"]) if run and "scans" in run else None
    parts.append(_failed_section(rejected, levels, n_scans))
    if timings is not None and len(timings):
        parts.append(_cost_section(timings))
    if provenance:
        parts.append(_provenance_section(provenance, inputs_table, inputs_note))
    cfg = yaml.safe_dump(json.loads(json.dumps(dict(config), default=str)), sort_keys=False)
    parts += ['<h2 id="config">Config</h2>',
              "<details><summary>Config used (YAML; click to open)</summary>"
              f'<pre id="config-yaml">{html.escape(cfg)}</pre></details>']
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def write_report(path: str | os.PathLike, summary: Mapping[str, Any],
                 config: Mapping[str, Any], figures=None, title: str = "facegeo recognition report",
                 notes: Sequence[str] = (), **sections) -> Path:
    """Write a self-contained HTML report, atomically.

    Parameters
    ----------
    path : path-like
        Destination ``.html`` file.
    summary : mapping
        ``{method: {"rank1": .., "eer": .., "vr_at_far_0.001": .., "n_gallery": .., ...}}``,
        as in ``results/recognition/summary.json`` (its ``provenance`` entry, if any, is the
        default provenance record).
    config : mapping
        The config the run used (shown as YAML at the end, collapsed).
    figures : mapping of caption to PNG path, or sequence of PNG paths or (path, caption)
        Embedded as base64 data URIs, in order.
    title : str
    notes : sequence of str
        Paragraphs placed under the headline table.
    **sections
        Optional sections, each left out (or replaced by a sentence) when not given:

        - ``by_expression``: DataFrame ``method, expression, rank1, n_probes``
          (`expression_table`);
        - ``views``: sequence of ``(heading, caption, plotly figure dict)``
          (`facegeo.viz.view3d`);
        - ``rejected``: DataFrame ``scan_id, step, reason`` (`read_rejected`);
        - ``levels``: DataFrame from `levels_table`;
        - ``timings``: DataFrame from `read_benchmarks`;
        - ``provenance``: mapping from `facegeo.workflow.provenance.provenance`;
        - ``inputs_table``: name of the per-scan SHA-256 table beside the report;
        - ``inputs_note``: a warning shown under the provenance (e.g. inputs changed);
        - ``run``: mapping shown in the subtitle, e.g. ``{"scans": 60, "subjects": 10}``
          (``scans``: every input scan, rejected ones included).

    Returns
    -------
    Path
    """
    text = render_report(summary, config, figures, title, notes, **sections)
    path = Path(path)
    write_text(path, text)
    return path
