"""The course's one table of thesis sections, against the README and the landing page."""

from __future__ import annotations

import re
from pathlib import Path

from acmpc_lib.course import syllabus
from acmpc_lib.course.book import ChapterPage, _figure_index, _landing
from acmpc_lib.course.figures import Figure

ROOT = Path(__file__).resolve().parents[2]


def test_every_chapter_has_its_thesis_sections_and_the_readme_agrees():
    stems = sorted(p.stem for p in (ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
    assert sorted(syllabus.THESIS_SECTIONS) == sorted(s[:2] for s in stems)
    rows = dict(re.findall(r"^\| `(\d\d)_\w+` \| ([^|]+) \|", (ROOT / "README.md").read_text(),
                           re.MULTILINE))
    assert {k: v.strip() for k, v in rows.items()} == syllabus.THESIS_SECTIONS


def test_landing_shows_the_sections_and_captions_render_their_math():
    fig = Figure("07_closed_loop", 3, 1, b"", ("x",), name="07_tradeoff.png",
                 caption=r"the seam's trade-off at $\beta = 0.8$")
    page = ChapterPage("07_closed_loop", "Chapter 7", "07_closed_loop.html", [fig], [],
                       thesis="", seconds=0.0, objectives=[r"read $J_t(z) = z^\top V_t z$"])
    landing = _landing([page], [("07_closed_loop", "Chapter 7")])
    assert syllabus.THESIS_SECTIONS["07"] in landing
    assert "<math" in landing and "$" not in landing.split("<h2>")[1]
    figures = _figure_index([page], [("07_closed_loop", "Chapter 7")])
    caption = figures.split("<figcaption>")[1].split("</figcaption>")[0]
    assert "<math" in caption and "$" not in caption
