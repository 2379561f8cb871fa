"""The report page: sections of tables, figures and decision panels, written as HTML and as Markdown.

The HTML is self-contained (inline CSS, no scripts, nothing fetched); images are files beside it,
referenced by relative paths, so the folder can be copied or zipped as it is.
"""

from __future__ import annotations

import html
from dataclasses import dataclass, field
from pathlib import Path

from mdarqn_cli.report.tables import Table

CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 24px auto;
       max-width: 1180px; color: #222; line-height: 1.4; padding: 0 12px; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { border-bottom: 2px solid #ddd; padding-bottom: 4px;
       margin-top: 1.8em; } h3 { margin-bottom: 0.3em; }
.meta { color: #555; font-size: 0.92em; }
table { border-collapse: collapse; font-size: 0.82em; margin: 8px 0; }
th, td { border: 1px solid #ccc; padding: 3px 6px; text-align: right; white-space: nowrap; }
th { background: #f0f3f7; } th.group { text-align: center; background: #e3e9f1; }
td:first-child, th:first-child { text-align: left; }
tr:nth-child(even) td { background: #fafafa; }
td.pending { color: #999; font-style: italic; } td.failed { color: #c62828; font-weight: bold; }
td.progress { color: #b36b00; font-style: italic; }
.note { color: #555; font-size: 0.85em; max-width: 1000px; }
.scroll { overflow-x: auto; }
figure { margin: 12px 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.88em; color: #333; }
.panels { display: flex; flex-wrap: wrap; gap: 14px; }
.panel { flex: 0 1 560px; }
.ok { color: #1a7f37; font-weight: bold; } .bad { color: #c62828; font-weight: bold; }
"""


@dataclass
class Figure:
    """An image beside the page (`file` relative to it) with its caption."""

    file: str
    caption: str
    correct: bool | None = None  # for decision panels: the caption's verdict colour


@dataclass
class Section:
    title: str
    blocks: list[Table | Figure | str | list[Figure]] = field(default_factory=list)


def _cell_class(text: str) -> str:
    if text == "pending":
        return ' class="pending"'
    if text.startswith("in progress") or text.startswith("next:"):
        return ' class="progress"'
    if text.startswith("failed"):
        return ' class="failed"'
    return ""


def table_html(t: Table) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in t.columns)
    if t.groups:
        top = "".join(f'<th colspan="{n}" class="group">{html.escape(g)}</th>' for g, n in t.groups)
        head = f"{top}</tr><tr>{head}"
    body = "\n".join("<tr>" + "".join(f"<td{_cell_class(c)}>{html.escape(c)}</td>" for c in r) + "</tr>"
                     for r in t.rows)
    note = f'<p class="note">{html.escape(t.note)}</p>' if t.note else ""
    return (f"<h3>{html.escape(t.title)}</h3>\n<div class=\"scroll\"><table><thead><tr>{head}</tr></thead>\n"
            f"<tbody>\n{body}\n</tbody></table></div>{note}")


def _figure_html(f: Figure) -> str:
    cls = "" if f.correct is None else (' class="ok"' if f.correct else ' class="bad"')
    verdict = "" if f.correct is None else f"<span{cls}>{'correct' if f.correct else 'wrong'}</span> · "
    return (f'<figure><img src="{html.escape(f.file)}" alt="{html.escape(f.caption)}">'
            f"<figcaption>{verdict}{html.escape(f.caption)}</figcaption></figure>")


def to_html(title: str, meta: list[str], sections: list[Section]) -> str:
    parts = [f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
             f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>"]
    parts += [f'<p class="meta">{html.escape(m)}</p>' for m in meta]
    for s in sections:
        parts.append(f"<h2>{html.escape(s.title)}</h2>")
        for b in s.blocks:
            if isinstance(b, Table):
                parts.append(table_html(b))
            elif isinstance(b, Figure):
                parts.append(_figure_html(b))
            elif isinstance(b, list):
                parts.append('<div class="panels">' + "".join(
                    f'<div class="panel">{_figure_html(f)}</div>' for f in b) + "</div>")
            else:
                parts.append(f"<p>{html.escape(b)}</p>")
    parts.append("</body></html>\n")
    return "\n".join(parts)


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


def table_md(t: Table) -> str:
    lines = [f"### {t.title}", "", "| " + " | ".join(_md_escape(c) for c in t.columns) + " |",
             "|" + "|".join(":---" if i == 0 else "---:" for i in range(len(t.columns))) + "|"]
    lines += ["| " + " | ".join(_md_escape(c) for c in r) + " |" for r in t.rows]
    if t.note:
        lines += ["", f"_{t.note}_"]
    return "\n".join(lines)


def _figure_md(f: Figure) -> str:
    verdict = "" if f.correct is None else ("**correct** · " if f.correct else "**wrong** · ")
    return f"![{f.caption}]({f.file})\n\n{verdict}{f.caption}"


def to_markdown(title: str, meta: list[str], sections: list[Section]) -> str:
    parts = [f"# {title}", "", *[f"{m}  " for m in meta]]
    for s in sections:
        parts += ["", f"## {s.title}", ""]
        for b in s.blocks:
            if isinstance(b, Table):
                parts.append(table_md(b))
            elif isinstance(b, Figure):
                parts.append(_figure_md(b))
            elif isinstance(b, list):
                parts += [_figure_md(f) + "\n" for f in b]
            else:
                parts.append(b)
            parts.append("")
    return "\n".join(parts).rstrip() + "\n"


def write_page(out: Path, title: str, meta: list[str], sections: list[Section]) -> Path:
    """Write out/index.html and out/index.md; returns the HTML's path."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "index.md").write_text(to_markdown(title, meta, sections))
    page = out / "index.html"
    page.write_text(to_html(title, meta, sections))
    return page
