"""Every chapter is framed the same way (issue 14.3): objectives, prerequisites, time, summary,
and the thesis cited by its title in the first cell."""

from __future__ import annotations

import nbformat
import pytest

from acmpc_lib.course.chapters import chapter_paths, find_root, learning_objectives
from acmpc_lib.course.syllabus import CITATION

CHAPTERS = chapter_paths(find_root())
THESIS_TITLE = CITATION.split(".")[0].lower()


def _markdown(nb) -> list[str]:
    return [c["source"] for c in nb["cells"] if c["cell_type"] == "markdown"]


@pytest.mark.parametrize("path", CHAPTERS, ids=[p.stem for p in CHAPTERS])
def test_chapter_opens_with_objectives_prerequisites_time_and_citation(path):
    nb = nbformat.read(path, as_version=4)
    opening = " ".join(_markdown(nb)[:2]).lower()
    assert len(learning_objectives(nb)) >= 2, "a bullet list under 'After this chapter you can'"
    assert "prerequisite" in opening
    assert "time:" in opening or "estimated time" in opening
    assert THESIS_TITLE in " ".join(opening.split()), "the thesis cited by its title"


@pytest.mark.parametrize("path", CHAPTERS, ids=[p.stem for p in CHAPTERS])
def test_chapter_closes_with_a_summary(path):
    """The last cell is the summary: markdown, or a code cell that renders it from the results."""
    nb = nbformat.read(path, as_version=4)
    last = nb["cells"][-1]["source"].lower()
    assert "summary" in last


def test_the_objective_parser_reads_a_bullet_list():
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_markdown_cell(
        "# Chapter 9\n\n**After this chapter you can**\n* plan a motion;\n"
        "* explain why\n  it slides.\n\n**Prerequisites:** chapter 1.")])
    assert learning_objectives(nb) == ["plan a motion", "explain why it slides"]
    assert learning_objectives(nbformat.v4.new_notebook()) == []
