"""Build-time math: every formula becomes MathML, code is left alone, failures are visible."""

from __future__ import annotations

import glob
import re
from pathlib import Path

import nbformat

from acmpc_lib.course.mathml import MathStats, render_math

ROOT = Path(__file__).resolve().parents[2]


def test_inline_display_and_code_spans():
    stats = MathStats()
    out = render_math("a $x_1$ b `$HOME` c\n\n$$\\frac{a}{b}$$\n\nand \\(y\\) \\[z\\]", stats)
    assert stats.rendered == 4 and not stats.failed
    assert out.count('display="inline"') == 2 and out.count('display="block"') == 2
    assert "`$HOME`" in out
    assert "<mfrac>" in out and "<msub>" in out
    assert "$" not in out.replace("`$HOME`", "")


def test_unparseable_formula_is_kept_visible_and_counted():
    stats = MathStats()
    out = render_math("broken $\\frac{$ here", stats)
    assert stats.failed == ["\\frac{"] and stats.rendered == 0
    assert '<code class="math-error">\\frac{</code>' in out


def test_every_formula_of_the_chapters_converts():
    stats = MathStats()
    for path in sorted(glob.glob(str(ROOT / "notebooks" / "[0-9][0-9]_*.ipynb"))):
        for cell in nbformat.read(path, 4).cells:
            if cell.cell_type == "markdown":
                out = render_math(cell.source, stats)
                prose = re.sub(r"`[^`]*`", "", re.sub(r"```.*?```", "", out, flags=re.DOTALL))
                assert "$" not in prose.replace("\\$", ""), (path, cell.source[:200])
    assert stats.rendered > 100
    assert not stats.failed, stats.failed[:5]
