"""The report: one self-contained ``index.html`` (figures embedded as base64) and ``report.md``.

A report is a list of ``Section`` s, one per study, each with tables, figures, hypotheses (their
verdicts computed in ``reports.stats``), the paper's numbers beside ours, and notes (what is
missing and why). The page has no script and no external resource, so it opens anywhere,
offline, and a headless browser renders it without console errors.
"""

from __future__ import annotations

import base64
import html
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import pandas as pd

from socialdrive.traffic.atomic import atomic_write

MIME = {".png": "image/png", ".gif": "image/gif", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}


@dataclass
class Table:
    caption: str
    df: pd.DataFrame
    note: str = ""
    csv: str = ""  # path of the table's CSV file, relative to the report folder


@dataclass
class Figure:
    caption: str
    path: str  # absolute, or relative to the report folder


@dataclass
class Section:
    study: str
    title: str
    intro: str = ""
    tables: list[Table] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    hypotheses: list[Any] = field(default_factory=list)  # reports.stats.Hypothesis
    paper: list[Table] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _fmt_cell(v: Any) -> str:
    if isinstance(v, float):
        if v != v:
            return "–"
        return f"{v:.4g}"
    return str(v)


def _table_html(t: Table) -> str:
    df = t.df
    head = "".join(
        f"<th>{html.escape(str(c))}</th>" for c in ([df.index.name or ""] if _show_index(df) else []) + list(df.columns)
    )
    rows = []
    for idx, r in df.iterrows():
        cells = [f"<th>{html.escape(str(idx))}</th>"] if _show_index(df) else []
        cells += [f"<td>{html.escape(_fmt_cell(v))}</td>" for v in r.tolist()]
        rows.append("<tr>" + "".join(cells) + "</tr>")
    note = f"<p class='note'>{html.escape(t.note)}</p>" if t.note else ""
    csv = f" <span class='csv'>({html.escape(t.csv)})</span>" if t.csv else ""
    return (
        f"<figure class='table'><figcaption>{html.escape(t.caption)}{csv}</figcaption>"
        f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>{note}</figure>"
    )


def _show_index(df: pd.DataFrame) -> bool:
    return not isinstance(df.index, pd.RangeIndex)


def _img_html(fig: Figure, base: Path) -> str:
    path = Path(fig.path)
    path = path if path.is_absolute() else base / path
    if not path.exists():
        return f"<p class='missing'>figure missing: {html.escape(str(fig.path))}</p>"
    mime = MIME.get(path.suffix.lower(), "application/octet-stream")
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (
        f"<figure><img alt='{html.escape(fig.caption, quote=True)}' src='data:{mime};base64,{data}'>"
        f"<figcaption>{html.escape(fig.caption)}</figcaption></figure>"
    )


CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:2rem auto;max-width:1100px;
padding:0 1rem;color:#222;line-height:1.45}
h1{font-size:1.6rem}h2{border-bottom:1px solid #ccc;padding-bottom:.2rem;margin-top:2.5rem}
table{border-collapse:collapse;font-size:.85rem;margin:.3rem 0}th,td{border:1px solid #ccc;padding:.2rem .45rem;
text-align:right}thead th{background:#f0f0f0}tbody th{text-align:left;background:#fafafa}
figure{margin:1rem 0}figcaption{font-size:.85rem;color:#444;margin:.2rem 0}img{max-width:100%;height:auto}
.verdict{display:inline-block;padding:.05rem .5rem;border-radius:.6rem;font-weight:600;font-size:.85rem}
.supported{background:#d4edda;color:#155724}.not-supported{background:#f8d7da;color:#721c24}
.inconclusive{background:#fff3cd;color:#856404}.note{font-size:.8rem;color:#555}
.missing{color:#a00}.paper{background:#f7f9fc;border-left:3px solid #9ab;padding:.2rem .8rem}
.csv{color:#777;font-size:.75rem}nav a{margin-right:.8rem}code{background:#f3f3f3;padding:0 .2rem}
"""


def _verdict_class(verdict: str) -> str:
    return verdict.replace(" ", "-")


def render_html(sections: Sequence[Section], base: Path, title: str, meta: dict[str, Any]) -> str:
    out = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<meta name='viewport' content='width=device-width, initial-scale=1'>",
        f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
    ]
    out.append(
        "<p>" + " · ".join(f"<b>{html.escape(str(k))}</b>: {html.escape(str(v))}" for k, v in meta.items()) + "</p>"
    )
    out.append("<nav>" + "".join(f"<a href='#{s.study}'>{html.escape(s.title)}</a>" for s in sections) + "</nav>")
    hyps = sorted((h for s in sections for h in s.hypotheses), key=lambda h: h.name)
    if hyps:
        out.append(
            "<h2 id='hypotheses'>Hypotheses</h2><table><thead><tr><th>hypothesis</th><th>claim</th>"
            "<th>verdict (our data)</th><th>statistic</th></tr></thead><tbody>"
        )
        for h in hyps:
            out.append(
                f"<tr><th>{h.name}</th><td style='text-align:left'>{html.escape(h.claim)}</td>"
                f"<td><span class='verdict {_verdict_class(h.verdict)}'>{html.escape(h.verdict)}</span></td>"
                f"<td style='text-align:left'>{html.escape(h.summary)}</td></tr>"
            )
        out.append("</tbody></table>")
    for s in sections:
        out.append(f"<h2 id='{s.study}'>{html.escape(s.title)}</h2>")
        if s.intro:
            out.append(f"<p>{html.escape(s.intro)}</p>")
        for h in s.hypotheses:
            out.append(
                f"<p><b>{h.name}</b> <span class='verdict {_verdict_class(h.verdict)}'>"
                f"{html.escape(h.verdict)}</span> {html.escape(h.summary)}</p>"
            )
        for t in s.tables:
            out.append(_table_html(t))
        if s.paper:
            out.append("<div class='paper'><p><b>The paper reports</b></p>")
            out.extend(_table_html(t) for t in s.paper)
            out.append("</div>")
        for f in s.figures:
            out.append(_img_html(f, base))
        for n in s.notes:
            out.append(f"<p class='note'>{html.escape(n)}</p>")
    out.append(f"<p class='note'>written {time.strftime('%Y-%m-%d %H:%M:%S')} by socialdrive report</p>")
    out.append("</body></html>")
    return "\n".join(out)


def _md_table(t: Table) -> str:
    df = t.df
    show = _show_index(df)
    cols = ([df.index.name or ""] if show else []) + [str(c) for c in df.columns]
    lines = [
        f"**{t.caption}**" + (f" (`{t.csv}`)" if t.csv else ""),
        "",
        "| " + " | ".join(cols) + " |",
        "|" + "---|" * len(cols),
    ]
    for idx, r in df.iterrows():
        cells = ([str(idx)] if show else []) + [_fmt_cell(v) for v in r.tolist()]
        lines.append("| " + " | ".join(cells) + " |")
    if t.note:
        lines += ["", f"_{t.note}_"]
    return "\n".join(lines) + "\n"


def render_markdown(sections: Sequence[Section], base: Path, title: str, meta: dict[str, Any]) -> str:
    out = [f"# {title}", "", " · ".join(f"**{k}**: {v}" for k, v in meta.items()), ""]
    hyps = sorted((h for s in sections for h in s.hypotheses), key=lambda h: h.name)
    if hyps:
        out += ["## Hypotheses", "", "| | claim | verdict | statistic |", "|---|---|---|---|"]
        out += [f"| {h.name} | {h.claim} | **{h.verdict}** | {h.summary} |" for h in hyps]
        out.append("")
    for s in sections:
        out += [f"## {s.title}", ""]
        if s.intro:
            out += [s.intro, ""]
        for t in s.tables:
            out.append(_md_table(t))
        for t in s.paper:
            out.append("The paper reports: " + _md_table(t))
        for f in s.figures:
            p = Path(f.path)
            rel = os.path.relpath(p, base) if p.is_absolute() else str(p)
            out += [f"![{f.caption}]({rel})", ""]
        for n in s.notes:
            out += [f"> {n}", ""]
    return "\n".join(out)


def _write_text_atomic(text: str, path: Path) -> Path:
    return atomic_write(path, text)


def write_report(
    sections: Sequence[Section],
    out_dir: str | os.PathLike,
    title: str = "socialdrive report",
    meta: dict[str, Any] | None = None,
) -> tuple[Path, Path]:
    """Write ``out_dir/index.html`` and ``out_dir/report.md``; returns both paths."""
    base = Path(out_dir)
    meta = dict(meta or {})
    page = _write_text_atomic(render_html(sections, base, title, meta), base / "index.html")
    md = _write_text_atomic(render_markdown(sections, base, title, meta), base / "report.md")
    return page, md
