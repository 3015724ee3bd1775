"""Every chapter's solution notebook, graded as a student's submission: all solved.

And the hand-out of a widget chapter (chapter 7, five ``interact`` sliders), graded as handed
out: nothing solved. Each chapter executes in full here (2-3 minutes on two cores for all of
them, once 6.5), which the default ``pytest`` already does once per chapter
(``tests/course/test_chapters.py`` runs each chapter with its solutions in one kernel; the
grader on synthetic notebooks, one with a widget, is ``test_grade.py``). So these run only
with ``ACMPC_GRADE_ALL=1``:
CI runs them after the suite (``.ci/run``), and a teacher runs them before handing out a
course (``ACMPC_GRADE_ALL=1 pytest tests/course/test_grade_solutions.py``).
"""

from __future__ import annotations

import os
from pathlib import Path

import nbformat
import pytest

from acmpc_lib.course.chapters import chapter_paths, find_root, load_chapters, strip_notebook
from acmpc_lib.course.grade import NOT_YET, SOLVED, grade_file

ROOT = Path(__file__).resolve().parents[2]
STEMS = [p.stem for p in chapter_paths(find_root(str(ROOT)))]

pytestmark = pytest.mark.skipif(os.environ.get("ACMPC_GRADE_ALL") != "1",
                                reason="set ACMPC_GRADE_ALL=1 to grade every solution notebook "
                                       "(CI does, after the suite)")


# longer than the suite's 120 s: one test executes a whole chapter inside the grader's
# sandbox (the longest, chapters 6, 7 and 9, take 20-40 s), budget 240 s. The one CI run
# that passed 240 s here was the widget hang of nbclient's Output-widget mimic (fixed in
# acmpc_lib/course/execute.py; chapter 6 is a widget chapter)
@pytest.mark.timeout(300)
@pytest.mark.parametrize("stem", STEMS)
def test_every_solution_notebook_grades_all_solved(stem, tmp_path):
    chapters = load_chapters(find_root(str(ROOT)), [stem[:3]])
    source = ROOT / "notebooks" / "solutions" / f"{stem}_solutions.ipynb"
    path = tmp_path / f"alice_{stem}.ipynb"
    nbformat.write(strip_notebook(nbformat.read(source, as_version=4)), path)
    r = grade_file(path, chapters, ROOT, timeout=240)
    assert r.chapter == stem and r.status == "ok", f"{source.name}: {r.detail}"
    verdicts = {k: e.verdict for k, e in r.exercises.items()}
    assert set(verdicts) == {e.id for e in chapters[0].exercises} and len(verdicts) >= 2
    assert set(verdicts.values()) == {SOLVED}, r.exercises
    assert not any(e.flag for e in r.exercises.values()), r.exercises


#: the widget chapter whose hand-out is graded (five interact sliders)
WIDGET_CHAPTER = "07_closed_loop"


@pytest.mark.timeout(300)
def test_a_widget_chapter_as_handed_out_grades_nothing_solved(tmp_path):
    chapters = load_chapters(find_root(str(ROOT)), [WIDGET_CHAPTER[:3]])
    source = ROOT / "notebooks" / f"{WIDGET_CHAPTER}.ipynb"
    path = tmp_path / f"alice_{WIDGET_CHAPTER}.ipynb"
    nbformat.write(strip_notebook(nbformat.read(source, as_version=4), chapter=WIDGET_CHAPTER),
                   path)
    r = grade_file(path, chapters, ROOT, timeout=240)
    assert r.chapter == WIDGET_CHAPTER and r.student == "alice"
    assert r.status == "ok", f"{source.name}: {r.detail}"
    verdicts = {k: e.verdict for k, e in r.exercises.items()}
    assert set(verdicts) == {e.id for e in chapters[0].exercises} and len(verdicts) >= 2
    assert set(verdicts.values()) == {NOT_YET}, r.exercises
