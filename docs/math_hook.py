"""MkDocs hook: render the pages' LaTeX to MathML when the site is built.

``pymdownx.arithmatex`` (generic mode) wraps inline math as
``<span class="arithmatex">\\(...\\)</span>`` and display math as
``<div class="arithmatex">\\[...\\]</div>``. This hook replaces each with the MathML
that ``latex2mathml`` gives, which browsers draw natively: the site needs no math
script, no stylesheet and no network to show its formulas.
"""

from __future__ import annotations

import html
import re

from latex2mathml.converter import convert

_INLINE = re.compile(r'<span class="arithmatex">\\\((.*?)\\\)</span>', re.DOTALL)
_DISPLAY = re.compile(r'<div class="arithmatex">\\\[(.*?)\\\]</div>', re.DOTALL)


def render_math(page_html: str) -> str:
    """``page_html`` with every arithmatex span and div replaced by MathML."""

    def inline(match: re.Match[str]) -> str:
        return convert(html.unescape(match.group(1)), display="inline")

    def display(match: re.Match[str]) -> str:
        mathml = convert(html.unescape(match.group(1)), display="block")
        return f'<div class="math-display">{mathml}</div>'

    return _INLINE.sub(inline, _DISPLAY.sub(display, page_html))


def on_page_content(html_text: str, page, config, files) -> str:  # noqa: ARG001
    """Render the math of every page."""
    return render_math(html_text)
