"""MkDocs hook: the code's docstrings cross-reference with Sphinx roles (``:class:`X```,
``:func:`~a.b.c```), which mkdocstrings renders as the role's name before the code. Keep the
code, drop the role, and show only the last name where Sphinx's ``~`` asks for it."""

from __future__ import annotations

import re
from typing import Any

_ROLE = re.compile(r":(?:class|func|meth|mod|data|attr|exc|obj|const):<code>(~?)([^<]+)</code>")


def _code(match: re.Match[str]) -> str:
    short, target = match.group(1), match.group(2)
    return f"<code>{target.rsplit('.', 1)[-1] if short else target}</code>"


def on_page_content(html: str, **kwargs: Any) -> str:
    """The page's HTML with the Sphinx roles removed."""
    return _ROLE.sub(_code, html)
