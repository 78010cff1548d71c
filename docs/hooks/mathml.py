r"""A mkdocs hook: the pages' math rendered to MathML when the site is built.

``pymdownx.arithmatex`` (generic mode) leaves ``\\(...\\)`` and ``\\[...\\]`` in spans and divs of
class ``arithmatex``; this hook replaces each with MathML (``latex2mathml``), which browsers draw
themselves. The site then needs no script from the network to show its formulas.
"""

from __future__ import annotations

import html
import re

from latex2mathml.converter import convert

_MATH = re.compile(
    r'<(?P<tag>span|div) class="arithmatex">\s*(?:\\\((?P<inline>.*?)\\\)|\\\[(?P<block>.*?)\\\])\s*</(?P=tag)>',
    re.S,
)


def _mathml(match: re.Match) -> str:
    block = match["block"] is not None
    tex = html.unescape(match["block"] if block else match["inline"])
    return convert(tex.strip(), display="block" if block else "inline")


def on_page_content(html_text: str, **_kwargs) -> str:
    """Replace every arithmatex span and div of a page by its MathML."""
    return _MATH.sub(_mathml, html_text)
