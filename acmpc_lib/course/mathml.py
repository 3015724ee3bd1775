"""LaTeX math in markdown rendered to MathML at build time (no MathJax, no network).

Browsers render MathML Core natively, so the course website needs no script for its math.
:func:`render_math` replaces ``$...$``, ``$$...$$``, ``\\(...\\)`` and ``\\[...\\]`` outside code
spans and fenced code by ``<math>`` elements produced by ``latex2mathml``.
"""

from __future__ import annotations

import html
import re
from dataclasses import dataclass, field

_CODE = re.compile(r"(```.*?```|~~~.*?~~~|`[^`\n]*`)", re.DOTALL)
_MATH = re.compile(
    r"(?<!\\)\$\$(?P<d1>.+?)(?<!\\)\$\$"
    r"|\\\[(?P<d2>.+?)\\\]"
    r"|\\\((?P<i2>.+?)\\\)"
    r"|(?<![\\$])\$(?!\s)(?P<i1>[^$\n]*?(?:\n[^$\n]+?)?)(?<![\s\\])\$(?!\$)",
    re.DOTALL)
_ENV = re.compile(r"\\begin\{(equation|align|gather)(\*?)\}(.*?)\\end\{\1\2\}", re.DOTALL)


@dataclass
class MathStats:
    """How many formulas were rendered and which ones latex2mathml could not convert."""

    rendered: int = 0
    failed: list[str] = field(default_factory=list)


def to_mathml(latex: str, display: bool) -> str:
    """One formula as a ``<math>`` element (raises on LaTeX latex2mathml cannot parse)."""
    from latex2mathml.converter import convert

    tex = _ENV.sub(lambda m: r"\begin{aligned}" + m.group(3) + r"\end{aligned}"
                   if m.group(1) == "align" else m.group(3), latex.strip())
    tex = tex.replace(r"\\[4pt]", r"\\").replace(r"\!", "")
    out = convert(tex, display="block" if display else "inline")
    return out.replace("<math ", f'<math data-latex="{html.escape(latex.strip())}" ', 1)


def render_math(markdown: str, stats: MathStats | None = None) -> str:
    """Markdown with every formula replaced by MathML (code spans left alone).

    A formula latex2mathml cannot convert stays as LaTeX in a ``<code class="math-error">``
    and is recorded in ``stats.failed``.
    """
    stats = stats if stats is not None else MathStats()

    def repl(m: re.Match) -> str:
        display = m.group("d1") is not None or m.group("d2") is not None
        latex = next(g for g in (m.group("d1"), m.group("d2"), m.group("i1"), m.group("i2"))
                     if g is not None)
        try:
            mathml = to_mathml(latex, display)
        except Exception:  # noqa: BLE001 - any parser failure becomes a visible fallback
            stats.failed.append(latex)
            return f'<code class="math-error">{html.escape(latex)}</code>'
        stats.rendered += 1
        return f"\n\n{mathml}\n\n" if display else mathml

    parts = _CODE.split(markdown)
    return "".join(p if i % 2 else _MATH.sub(repl, p) for i, p in enumerate(parts))
