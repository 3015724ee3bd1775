"""The chapters as shipped do not solve their own exercises: every check, called on its exercise
cell's default stub, says "not yet".

The chapter is not executed. From each exercise's check cell (found as ``acmpc grade`` finds
it) the statements before the check call are run in an empty namespace (with ``np`` and the
check itself), then the call. A check cell whose call needs what the chapter computed earlier
(a problem, a plan, a controller) cannot be judged this way and is skipped, naming what it
needs; chapters 9 and 11, whose checks take only the student's answer, may not skip. The
whole module runs in about a second (two stubs run a short closed loop: 7.1 and 7.2).
"""

from __future__ import annotations

import ast
import importlib
import json
from pathlib import Path

import numpy as np
import pytest

from acmpc_lib.course.chapters import load_chapters
from acmpc_lib.exercises import ExerciseFeedback

ROOT = Path(__file__).resolve().parents[2]
#: chapters whose every check cell must be judged from its stub alone
SELF_CONTAINED = ("09", "11")

CASES = [(ch, spec) for ch in load_chapters(ROOT) for spec in ch.exercises]


def _is_check_call(node: ast.AST, name: str) -> bool:
    value = getattr(node, "value", None)
    return (isinstance(node, (ast.Assign, ast.Expr)) and isinstance(value, ast.Call)
            and isinstance(value.func, ast.Name) and value.func.id == name)


def _stub_feedback(chapter, spec) -> ExerciseFeedback:
    """The check's feedback on the stub of its cell, or ``pytest.skip`` if the call needs the
    chapter's state."""
    nb = json.loads(chapter.path.read_text())
    tree = ast.parse("".join(nb["cells"][spec.cell]["source"]))
    call = next(i for i, node in enumerate(tree.body) if _is_check_call(node, spec.check))
    answer = [node for node in tree.body[:call] if not isinstance(node, ast.Expr) and not (
        isinstance(node, ast.ImportFrom) and str(node.module).startswith("acmpc_lib.exercises"))]
    module = importlib.import_module(f"acmpc_lib.exercises.ch{chapter.number}")
    ns: dict = {"np": np, spec.check: getattr(module, spec.check)}
    result = ast.Assign([ast.Name("feedback_", ast.Store())], tree.body[call].value)
    for node in [*answer, ast.fix_missing_locations(ast.copy_location(result, tree.body[call]))]:
        try:   # a print or a plot is not part of the answer; the check call comes last
            exec(compile(ast.Module([node], []), str(chapter.path), "exec"), ns)  # noqa: S102
        except NameError as err:
            reason = f"{spec.id}'s check cell needs the chapter's {err.name}"
            if chapter.number in SELF_CONTAINED:
                pytest.fail(reason)
            pytest.skip(reason)
    return ns["feedback_"]


@pytest.mark.parametrize(("chapter", "spec"), CASES,
                         ids=[f"{c.number}-{s.id}" for c, s in CASES])
def test_the_shipped_stub_is_not_yet_solved(chapter, spec):
    fb = _stub_feedback(chapter, spec)
    assert isinstance(fb, ExerciseFeedback) and fb.exercise.startswith(spec.id)
    assert fb.solved is False and fb.message.startswith("Not yet solved")


def test_every_self_contained_chapter_has_exercises():
    numbers = {c.number for c, _ in CASES}
    assert set(SELF_CONTAINED) <= numbers
