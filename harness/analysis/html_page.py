"""The reports' HTML primitives: escaping, tables, and the pages' one style sheet."""

from __future__ import annotations

import html


def escape(value: object) -> str:
    """``value`` as HTML text."""
    return html.escape(str(value))


def html_table(
    header: list[str] | None,
    rows: list[list[str]],
    numeric_from: int = 1,
    groups: list[tuple[str, int]] | None = None,
) -> str:
    """An HTML table whose cells are HTML already.

    Args:
        header: the column titles, or None for a table without a header.
        rows: the cells of each row.
        numeric_from: columns from this one on are numbers, aligned right.
        groups: (title, columns spanned) of a header row above ``header``.
    """

    def cells(tag: str, values: list[str]) -> str:
        return "".join(
            f'<{tag} class="num">{v}</{tag}>' if i >= numeric_from else f"<{tag}>{v}</{tag}>"
            for i, v in enumerate(values)
        )

    head = ""
    if groups:
        head += "<tr>" + "".join(f'<th colspan="{n}" class="group">{t}</th>' for t, n in groups) + "</tr>"
    if header is not None:
        head += f"<tr>{cells('th', header)}</tr>"
    body = "\n".join(f"<tr>{cells('td', row)}</tr>" for row in rows)
    thead = f"<thead>{head}</thead>\n" if head else ""
    return f'<div class="wide"><table>\n{thead}<tbody>\n{body}\n</tbody>\n</table></div>'


# The reports' style sheet; the two-arm report adds to it.
PAGE_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1b1b1b;
       max-width: 1420px; margin: 1.5em auto; padding: 0 1.5em; line-height: 1.45; }
h1 { font-size: 1.6em; margin-bottom: 0.1em; }
h2 { font-size: 1.25em; border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 2em; }
.sub { color: #555; margin-top: 0; }
nav a { margin-right: 1.2em; }
.wide { overflow-x: auto; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
th, td { padding: 0.28em 0.6em; border-bottom: 1px solid #e3e3e3; text-align: left; vertical-align: top; }
th { background: #f3f5f8; font-weight: 600; }
td.num, th.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tbody tr:hover { background: #fafbfd; }
figure { margin: 1.2em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { color: #333; font-size: 0.93em; }
figcaption ul { margin: 0.2em 0; }
.note { color: #555; font-size: 0.9em; }
.warn { background: #fff4d6; padding: 0.5em 0.8em; border-left: 4px solid #e0a800; }
code { font-family: ui-monospace, "DejaVu Sans Mono", Menlo, Consolas, monospace; font-size: 0.9em;
       white-space: nowrap; }
th.group { text-align: center; background: #e8edf4; border-left: 2px solid #fff; }
"""
