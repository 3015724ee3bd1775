"""Every chapter with its solutions, executed once: the chapter's cells run one time, each
exercise twice (the hand-out's stub and check, then the solution and the same check).

nbval does not run these notebooks again (root ``conftest.py``: ``MERGED_BY_TESTS``): each
heavy cell of a chapter would otherwise be computed twice, once for the chapter and once for
its solutions. What nbval checked still holds here (every cell runs, none raises), and more:
the hand-out's check says "not yet" and the solution's says "solved", read from the verdicts
the checks publish in a grading kernel. The grader itself executes every solution notebook,
and the hand-out of a widget chapter, in CI (``tests/course/test_grade_solutions.py``).
"""

from __future__ import annotations

import json
from pathlib import Path

import nbformat
import pytest

from acmpc_lib.course.execute import execute_notebook, kernel_env
from acmpc_lib.course.solutions import (
    HANDOUT,
    HANDOUT_CHECK,
    SOLUTION,
    SOLUTION_CHECK,
    STUB_MARKER,
    exercise_blocks,
    exercise_state_readers,
    merged_notebook,
)
from acmpc_lib.errors import ACMPCError
from acmpc_lib.exercises import FEEDBACK_MIME, GRADING_ENV

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = ROOT / "notebooks"
CHAPTERS = sorted(p.stem for p in NOTEBOOKS.glob("[0-9][0-9]_*.ipynb"))
MERGED = CHAPTERS


def _pair(stem: str) -> tuple[dict, dict]:
    chapter = json.loads((NOTEBOOKS / f"{stem}.ipynb").read_text())
    solutions = json.loads((NOTEBOOKS / "solutions" / f"{stem}_solutions.ipynb").read_text())
    return chapter, solutions


def test_every_chapter_has_its_solutions():
    assert CHAPTERS and all((NOTEBOOKS / "solutions" / f"{c}_solutions.ipynb").exists()
                            for c in CHAPTERS)


@pytest.mark.parametrize("stem", CHAPTERS)
def test_solutions_are_the_chapter_with_its_exercises_solved(stem):
    chapter, solutions = _pair(stem)
    blocks = exercise_blocks(chapter, solutions, name=stem)
    stubs = [i for blk in blocks for i in blk.stub
             if "".join(chapter["cells"][i]["source"]).lstrip().startswith(STUB_MARKER)]
    marked = [i for i, c in enumerate(chapter["cells"]) if c["cell_type"] == "code"
              and "".join(c["source"]).lstrip().startswith(STUB_MARKER)]
    assert stubs == marked and len(marked) >= 2  # every stub is solved, nothing else differs
    assert exercise_state_readers(chapter, solutions, name=stem) == []


def test_a_chapter_that_drifts_from_its_solutions_is_named():
    chapter, solutions = _pair("01_komo_structure")
    code = next(c for c in chapter["cells"] if c["cell_type"] == "code")
    code["source"] = ["x = 1  # edited in the chapter only\n"]
    with pytest.raises(ACMPCError, match="not an exercise stub"):
        exercise_blocks(chapter, solutions, name="01_komo_structure")


def test_a_cell_reading_the_exercise_state_is_found():
    chapter = {"cells": [
        {"cell_type": "code", "source": [f"{STUB_MARKER}\nanswer = None\n"]},
        {"cell_type": "code", "source": ["print(check_it(answer))\n"]},
        {"cell_type": "code", "source": ["later = 2 * answer\n"]}]}
    solutions = {"cells": [
        {"cell_type": "code", "source": [f"{STUB_MARKER}\nanswer = 42\n"]},
        *chapter["cells"][1:]]}
    assert exercise_state_readers(chapter, solutions) == [(2, "answer")]
    nb, roles = merged_notebook(chapter, solutions)
    assert [r for r, _ in roles] == [HANDOUT, HANDOUT_CHECK, SOLUTION, SOLUTION_CHECK, "chapter"]
    assert "".join(nb["cells"][2]["source"]).endswith("answer = 42\n")


def _verdicts(cell: dict) -> list[dict]:
    return [o["data"][FEEDBACK_MIME] for o in cell.get("outputs", [])
            if FEEDBACK_MIME in o.get("data", {})]


# longer than the suite's 120 s: one test executes a whole chapter and its exercises twice
# (the longest, chapters 6, 7 and 9, take 20-25 s each in the suite on a 2-core machine, much more
# under load)
@pytest.mark.timeout(300)
@pytest.mark.parametrize("stem", MERGED)
def test_chapter_and_solutions_run_and_the_checks_answer(stem):
    chapter, solutions = _pair(stem)
    nb, roles = merged_notebook(chapter, solutions, name=stem)
    run = execute_notebook(nbformat.reads(json.dumps(nb), as_version=4), NOTEBOOKS, timeout=240,
                           env=kernel_env({GRADING_ENV: "1"}))
    nb = run.nb
    assert run.status == "ok", f"{stem}: {run.detail}"
    blocks = exercise_blocks(chapter, solutions, name=stem)
    for k, blk in enumerate(blocks):
        if not blk.stub:
            continue  # a solution-only cell (an assert): it ran without raising
        handout = [v for c, (r, b) in zip(nb["cells"], roles, strict=True)
                   if b == k and r in (HANDOUT, HANDOUT_CHECK) for v in _verdicts(c)]
        solved = [v for c, (r, b) in zip(nb["cells"], roles, strict=True)
                  if b == k and r in (SOLUTION, SOLUTION_CHECK) for v in _verdicts(c)]
        where = f"{stem}, exercise cell {blk.stub[0]}"
        assert handout and not any(v["solved"] for v in handout), f"{where}: {handout}"
        # (a solution may also show a wrong answer being rejected; its own asserts ran above)
        assert any(v["solved"] for v in solved), f"{where}: {solved}"
