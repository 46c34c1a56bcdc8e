"""Docstrings written as plain text render as plain text.

mabsense's docstrings are mostly reStructuredText in Google style (napoleon reads the
``Args:``/``Attributes:`` sections), but many carry mathematics in plain text: ``|Z|``,
``|A(x)|`` (which reStructuredText reads as substitutions), proofs set out with hanging
indents, formulas aligned by spaces.  Two rules, applied after napoleon:

1. A bar outside a literal is text (``|Z|``, ``p(z | y)``), never a substitution: it is
   escaped, except where a line starts with "| " or "+-" (a line block, a table).
2. A docstring that docutils still cannot parse without a warning is shown as it is
   written, in one literal block, so its alignment survives and the build stays free of
   warnings that no reader would see.

A warning about a role or a directive of Sphinx (``:class:``, ``.. note::``) does not count:
plain docutils does not know them, Sphinx does.  Everything else the build warns about
(a target autodoc cannot import, a broken link in a page) still fails ``-W``.
"""

from __future__ import annotations

import inspect
import re
from typing import Any

import docutils.utils
from docutils.frontend import get_default_settings
from docutils.parsers.rst import Parser, directives, roles

#: A bar of ``|Z|`` or ``p(z | y)``: one not escaped, not doubled.
BAR = re.compile(r"(?<![\\|])\|(?!\|)")
#: Messages of plain docutils about what only Sphinx defines.
SPHINX_ONLY = ("Unknown interpreted text role", "Unknown directive type", "No role entry")


def escape_bars(lines: list[str]) -> list[str]:
    """The lines with every bar outside ``literals`` and literal blocks escaped."""
    out: list[str] = []
    block_indent: int | None = None  # the indentation of the line that opened a :: block
    for line in lines:
        indent = len(line) - len(line.lstrip())
        if block_indent is not None and line.strip() and indent <= block_indent:
            block_indent = None
        if block_indent is None:
            if not line.lstrip().startswith(("| ", "+-")):
                parts = line.split("``")
                parts[::2] = [BAR.sub(r"\\|", part) for part in parts[::2]]
                line = "``".join(parts)
            if line.rstrip().endswith("::"):
                block_indent = indent
        out.append(line)
    return out


def warnings_of(text: str) -> list[str]:
    """What plain docutils warns about ``text`` (level >= 2), Sphinx's own names aside."""
    found: list[str] = []

    def observe(message: Any) -> None:
        body = message.astext()
        if message["level"] >= 2 and not any(s in body for s in SPHINX_ONLY):
            found.append(body)

    settings = get_default_settings(Parser)
    settings.report_level = 5  # nothing printed: the observer collects
    settings.halt_level = 5
    document = docutils.utils.new_document("<docstring>", settings)
    document.reporter.attach_observer(observe)
    # Every directive and role is unknown here (filtered above): nothing a docstring
    # names is run, so nothing is registered twice in Sphinx's environment.
    saved = directives.directive, roles.role
    directives.directive = lambda *args: (None, [])
    roles.role = lambda *args: (None, [])
    try:
        Parser().parse(text, document)
    finally:
        directives.directive, roles.role = saved
    return found


def process(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """autodoc-process-docstring: rule 1, then rule 2 where rule 1 is not enough."""
    escaped = escape_bars(lines)
    if not warnings_of("\n".join(escaped)):
        lines[:] = escaped
        return
    original = inspect.getdoc(obj) if what in ("module", "class", "function", "method") else None
    source = original.splitlines() if original else list(lines)
    lines[:] = ["::", "", *("    " + line if line.strip() else "" for line in source), ""]


def setup(app: Any) -> dict[str, bool]:
    """Register the hook after napoleon's (priority 500)."""
    app.connect("autodoc-process-docstring", process, priority=600)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
