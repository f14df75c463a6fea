"""The report as a document: sections of blocks, rendered once to HTML and once to Markdown.

Content is built once (:mod:`thumbopt.report.content`) as immutable blocks; the two renderers
below only lay it out. Text may use `backticks` for code; everything else is escaped.

- HTML: one self-contained file (inline CSS, every figure a ``data:image/png;base64`` URI, no
  script, no external reference of any kind).
- Markdown: GitHub-flavoured tables; figures referenced as ``figures/<name>.png`` (the SVG beside
  it).
"""

from __future__ import annotations

import base64
import html
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from thumbopt.report import style as st


@dataclass(frozen=True)
class Text:
    """A paragraph. ``kind``: ``p`` | ``note`` | ``warning``."""

    text: str
    kind: str = "p"


@dataclass(frozen=True)
class Bullets:
    items: tuple[str, ...]


@dataclass(frozen=True)
class Table:
    """``header`` (k,), ``rows`` (n, k) of already formatted strings; numeric columns right-aligned."""

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    caption: str = ""

    def numeric(self) -> tuple[bool, ...]:
        num = re.compile(r"^[-+−]?[\d.,]+(\s*±\s*[\d.,]+)?\s*%?$|^-$|^—$")
        return tuple(
            all(num.match(r[i].strip() or "-") for r in self.rows) and bool(self.rows) for i in range(len(self.header))
        )


@dataclass(frozen=True)
class FigureRef:
    """A figure by name (its rendered PNG/SVG are in :attr:`Report.figures`)."""

    name: str


@dataclass(frozen=True)
class Details:
    """A long preformatted text, collapsed in HTML; in Markdown a pointer to ``md_link``."""

    summary: str
    text: str
    md_link: str = ""


Block = Text | Bullets | Table | FigureRef | Details


@dataclass(frozen=True)
class Section:
    id: str
    title: str
    blocks: tuple[Block, ...]
    level: int = 2


@dataclass(frozen=True)
class RenderedFigure:
    """One figure: ``png`` and ``svg`` bytes (None: no SVG asked for), PNG ``size_px`` (width,
    height), caption, alt text."""

    name: str
    png: bytes
    svg: bytes | None
    size_px: tuple[int, int]
    caption: str
    alt: str


@dataclass(frozen=True)
class Report:
    title: str
    subtitle: str
    sections: tuple[Section, ...]
    figures: dict[str, RenderedFigure] = field(default_factory=dict)
    problems: tuple[str, ...] = ()  # sections or figures that could not be made, in words


# ----------------------------------------------------------------------------------------- HTML
CSS = """
:root { --fg:#1b1b1b; --muted:#555; --rule:#d6d6d6; --band:#f3f6f9; --warn:#D55E00; --ok:#009E73; }
* { box-sizing: border-box; }
body { font-family: "DejaVu Sans", "Helvetica Neue", Arial, sans-serif; font-size: 15px; line-height: 1.5;
       color: var(--fg); max-width: 1100px; margin: 0 auto; padding: 24px 28px 64px; }
h1 { font-size: 26px; margin: 0 0 4px; } h2 { font-size: 21px; margin-top: 40px; border-bottom: 1px solid var(--rule);
     padding-bottom: 4px; } h3 { font-size: 17px; margin-top: 26px; }
.subtitle { color: var(--muted); margin: 0 0 18px; }
nav.toc { background: var(--band); padding: 10px 16px; border-radius: 4px; font-size: 14px; }
nav.toc ol { margin: 4px 0; padding-left: 22px; columns: 2; }
code { font-family: "DejaVu Sans Mono", Menlo, Consolas, monospace; font-size: 13px; background: #f2f2f2;
       padding: 0 3px; border-radius: 2px; }
p.note { color: var(--muted); font-size: 14px; }
p.warning { border-left: 4px solid var(--warn); background: #fdf1ea; padding: 6px 10px; }
table { border-collapse: collapse; margin: 10px 0 18px; font-size: 13.5px; }
caption { caption-side: top; text-align: left; color: var(--muted); padding-bottom: 4px; font-size: 13.5px; }
th, td { border-bottom: 1px solid var(--rule); padding: 3px 10px; text-align: left; vertical-align: top; }
th { background: var(--band); font-weight: 600; }
table.kv th { background: none; white-space: nowrap; }
td.num, th.num { text-align: right; font-variant-numeric: tabular-nums; }
td.num { white-space: nowrap; }
.table-wrap { max-width: 100%; overflow-x: auto; }
figure { margin: 14px 0 26px; } figure img { max-width: 100%; height: auto; display: block; }
figcaption { color: var(--muted); font-size: 14px; margin-top: 6px; max-width: 900px; }
figcaption a { color: inherit; }
details { margin: 8px 0 16px; } details pre { max-height: 480px; overflow: auto; background: #f7f7f7; padding: 10px;
       font-size: 12.5px; }
"""


def _inline_html(text: str) -> str:
    parts = re.split(r"(`[^`]+`)", text)
    return "".join(
        f"<code>{html.escape(p[1:-1])}</code>"
        if p.startswith("`") and p.endswith("`") and len(p) > 1
        else html.escape(p)
        for p in parts
    )


def _html_block(b: Block, report: Report) -> str:
    if isinstance(b, Text):
        cls = "" if b.kind == "p" else f' class="{b.kind}"'
        return f"<p{cls}>{_inline_html(b.text)}</p>"
    if isinstance(b, Bullets):
        return "<ul>" + "".join(f"<li>{_inline_html(i)}</li>" for i in b.items) + "</ul>"
    if isinstance(b, Table):
        num = b.numeric()
        cap = f"<caption>{_inline_html(b.caption)}</caption>" if b.caption else ""
        attr = tuple(' class="num"' if n else "" for n in num)
        if not any(h.strip() for h in b.header):  # a key-value table: no header row
            body = "".join(
                "<tr>"
                + "".join(
                    f"<{'th' if i == 0 else 'td'}{a}>{_inline_html(c)}</{'th' if i == 0 else 'td'}>"
                    for i, (c, a) in enumerate(zip(r, attr, strict=True))
                )
                + "</tr>"
                for r in b.rows
            )
            return f'<div class="table-wrap"><table class="kv">{cap}<tbody>{body}</tbody></table></div>'
        head = "".join(f"<th{a}>{_inline_html(h)}</th>" for h, a in zip(b.header, attr, strict=True))
        body = "".join(
            "<tr>" + "".join(f"<td{a}>{_inline_html(c)}</td>" for c, a in zip(r, attr, strict=True)) + "</tr>"
            for r in b.rows
        )
        return f'<div class="table-wrap"><table>{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>'
    if isinstance(b, FigureRef):
        f = report.figures[b.name]
        w, h = (round(v * st.DISPLAY_DPI / st.PNG_DPI) for v in f.size_px)
        data = base64.b64encode(f.png).decode("ascii")
        return (
            f'<figure id="fig-{html.escape(f.name)}"><img src="data:image/png;base64,{data}" width="{w}" '
            f'height="{h}" alt="{html.escape(f.alt)}" data-figure="{html.escape(f.name)}">'
            f"<figcaption>{_inline_html(f.caption)} (files: <code>figures/{html.escape(f.name)}.png</code>"
            + (", <code>.svg</code>" if f.svg is not None else "")
            + ")</figcaption></figure>"
        )
    if isinstance(b, Details):
        return f"<details><summary>{_inline_html(b.summary)}</summary><pre>{html.escape(b.text)}</pre></details>"
    raise TypeError(f"unknown block {type(b).__name__}")


def render_html(report: Report) -> str:
    toc = "".join(f'<li><a href="#{s.id}">{html.escape(s.title)}</a></li>' for s in report.sections if s.level == 2)
    body = []
    for s in report.sections:
        body.append(f'<section id="{s.id}"><h{s.level}>{html.escape(s.title)}</h{s.level}>')
        body.extend(_html_block(b, report) for b in s.blocks)
        body.append("</section>")
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        '<meta http-equiv="Content-Security-Policy" content="default-src \'none\'; img-src data:; '
        "style-src 'unsafe-inline'\">\n"
        f"<title>{html.escape(report.title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
        f'<h1>{html.escape(report.title)}</h1>\n<p class="subtitle">{_inline_html(report.subtitle)}</p>\n'
        f'<nav class="toc"><strong>Contents</strong><ol>{toc}</ol></nav>\n' + "\n".join(body) + "\n</body>\n</html>\n"
    )


# ------------------------------------------------------------------------------------- Markdown
def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _md_link(target: str, link_base: Path | None) -> str:
    """An absolute path made relative to the Markdown file's directory (links keep working when moved together)."""
    if link_base is not None and Path(target).is_absolute():
        return Path(os.path.relpath(target, link_base)).as_posix()
    return target


def _md_block(b: Block, report: Report, figures_dir: str, link_base: Path | None = None) -> str:
    if isinstance(b, Text):
        return ("> " if b.kind == "warning" else "") + b.text
    if isinstance(b, Bullets):
        return "\n".join(f"- {i}" for i in b.items)
    if isinstance(b, Table):
        num = b.numeric()
        lines = [f"*{b.caption}*", ""] if b.caption else []
        header = b.header if any(h.strip() for h in b.header) else ("item", "value") + ("",) * (len(b.header) - 2)
        lines.append("| " + " | ".join(_md_cell(h) for h in header) + " |")
        lines.append("| " + " | ".join("---:" if n else "---" for n in num) + " |")
        lines.extend("| " + " | ".join(_md_cell(c) for c in r) + " |" for r in b.rows)
        return "\n".join(lines)
    if isinstance(b, FigureRef):
        f = report.figures[b.name]
        alt = f.alt.replace("[", "(").replace("]", ")")
        svg = f" ([SVG]({figures_dir}/{f.name}.svg))" if f.svg is not None else ""
        return f"![{alt}]({figures_dir}/{f.name}.png)\n\n*{f.caption}*{svg}"
    if isinstance(b, Details):
        if b.md_link:
            link = _md_link(b.md_link, link_base)
            return f"{b.summary}: see [{Path(link).name}]({link})."
        return f"```\n{b.text}\n```"
    raise TypeError(f"unknown block {type(b).__name__}")


def render_markdown(report: Report, figures_dir: str = "figures", link_base: str | Path | None = None) -> str:
    """Markdown; ``link_base``: the directory the file will be written to (absolute links become relative)."""
    link_base = None if link_base is None else Path(link_base).resolve()
    out = [f"# {report.title}", "", report.subtitle, "", "Contents:", ""]
    out.extend(f"{i}. [{s.title}](#{s.id})" for i, s in enumerate([s for s in report.sections if s.level == 2], 1))
    for s in report.sections:
        out += ["", f'<a id="{s.id}"></a>', "", "#" * s.level + " " + s.title]
        for b in s.blocks:
            out += ["", _md_block(b, report, figures_dir, link_base)]
    return "\n".join(out) + "\n"
