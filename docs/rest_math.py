"""Griffe extension: the docstrings' reST math as the site's math, for the API reference.

handqp's docstrings write math the Sphinx way: ``:math:`...``` inline and
``.. math::`` for a display (its argument, its indented lines, or both). mkdocstrings
renders docstrings as Markdown, where those are plain text, and a one-line directive
even loses its backslashes (``\\|``) and stars (``f^*``) to Markdown. Before the
docstrings are parsed, this rewrites them as ``pymdownx.arithmatex`` math: a role
becomes ``\\(...\\)`` on one line, a directive one ``$$`` block per blank-separated
equation, at the directive's indentation. docs/math_hook.py then turns them into
MathML with the rest of the site's math. The docstrings themselves do not change.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":math:`([^`]+)`")
_DIRECTIVE = re.compile(r"^(?P<indent>[ \t]*)\.\. math::[ \t]*(?P<argument>.*)$")


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _displays(indent: str, lines: list[str]) -> list[str]:
    """One ``$$`` block per blank-separated group of ``lines``, at ``indent``."""
    out: list[str] = []
    group: list[str] = []
    for line in [*lines, ""]:
        if line.strip():
            group.append(indent + line.strip())
        elif group:
            out += ["", f"{indent}$$", *group, f"{indent}$$", ""]
            group = []
    return out


def rest_math_to_markdown(text: str) -> str:
    """``text`` (a docstring) with its reST math roles and directives as arithmatex math."""
    text = _ROLE.sub(lambda m: "\\(" + " ".join(m.group(1).split()) + "\\)", text)
    lines = text.split("\n")
    out: list[str] = []
    k = 0
    while k < len(lines):
        match = _DIRECTIVE.match(lines[k])
        if match is None:
            out.append(lines[k])
            k += 1
            continue
        depth = _indent(lines[k])
        body = [match.group("argument")]
        k += 1
        while k < len(lines) and (not lines[k].strip() or _indent(lines[k]) > depth):
            body.append(lines[k])
            k += 1
        out += _displays(match.group("indent"), body)
    return "\n".join(out)


class RestMath(griffe.Extension):
    """Rewrites every object's docstring with :func:`rest_math_to_markdown`."""

    def on_object(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None and "math:" in obj.docstring.value:
            obj.docstring.value = rest_math_to_markdown(obj.docstring.value)
