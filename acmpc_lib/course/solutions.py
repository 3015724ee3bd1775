"""A chapter and its solutions notebook: compared, and merged into one run.

``notebooks/solutions/NN_name_solutions.ipynb`` is the chapter ``notebooks/NN_name.ipynb``
with each exercise's stub (code cells starting with :data:`STUB_MARKER`) replaced by its
solution, plus solution-only cells (asserts on the check's verdict). Markdown may differ
(a title saying "solutions"); every other code cell is the chapter's, character for
character. :func:`exercise_blocks` finds the places where the two differ and raises
:class:`~acmpc_lib.errors.ACMPCError` when a difference is not such a block, so the two
notebooks cannot drift apart unnoticed.

:func:`merged_notebook` builds one notebook that runs the chapter's cells once and each
exercise twice: first the hand-out's stub and the cells down to its check (the hand-out's
verdict), then the solution and the same cells again (the solution's verdict). The test
suite executes that instead of the chapter and its solutions one after the other, which
would compute every heavy cell twice. Its premise, that the cells after an exercise do not
read what the exercise cells assigned (so they run the same after the stub or after the
solution), is checked by :func:`exercise_state_readers`.
"""

from __future__ import annotations

import ast
import copy
import difflib
from dataclasses import dataclass

from acmpc_lib.course.chapters import check_calls
from acmpc_lib.errors import ACMPCError

#: first line of every exercise stub cell in a chapter
STUB_MARKER = "# EXERCISE: modify here"

#: roles of the cells of :func:`merged_notebook`
CHAPTER, HANDOUT, HANDOUT_CHECK, SOLUTION, SOLUTION_CHECK = (
    "chapter", "handout", "handout-check", "solution", "solution-check")


def _source(cell: dict) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else src


def _is_code(cell: dict) -> bool:
    return cell.get("cell_type") == "code"


@dataclass(frozen=True)
class ExerciseBlock:
    """Where the chapter and its solutions differ in code.

    stub: chapter cell indices replaced by the solution (empty for a solution-only
    addition); solution: the solutions notebook's cell indices there; check: chapter cell
    indices after the block, down to and including the first cell that calls a
    ``check_...`` function (empty when the stub calls the check itself, or for an addition).
    """

    stub: tuple[int, ...]
    solution: tuple[int, ...]
    check: tuple[int, ...]


def exercise_blocks(chapter: dict, solutions: dict, *, name: str = "the chapter"
                    ) -> list[ExerciseBlock]:
    """The exercise blocks of ``chapter`` (a notebook dict) against ``solutions``.

    Raises :class:`ACMPCError` naming the cell when a chapter code cell differs from the
    solutions without being an exercise stub, or a stub has no solution.
    """
    a, b = chapter["cells"], solutions["cells"]
    sa, sb = [_source(c) for c in a], [_source(c) for c in b]
    ops = difflib.SequenceMatcher(a=sa, b=sb, autojunk=False).get_opcodes()
    blocks: list[ExerciseBlock] = []
    for k, (tag, i1, i2, j1, j2) in enumerate(ops):
        if tag == "equal":
            continue
        stub = tuple(i for i in range(i1, i2) if _is_code(a[i]))
        sol = tuple(j for j in range(j1, j2) if _is_code(b[j]))
        if not stub and not sol:
            continue  # markdown only (a title)
        if stub and not any(sa[i].lstrip().startswith(STUB_MARKER) for i in stub):
            raise ACMPCError(
                f"{name}: code cell {stub[0]} differs from the solutions notebook but is not an "
                f"exercise stub (a code cell starting with {STUB_MARKER!r}): make the two "
                "notebooks equal outside the exercises.")
        if stub and not sol:
            raise ACMPCError(f"{name}: the exercise stub in cell {stub[0]} has no solution "
                             "cell in the solutions notebook.")
        check: tuple[int, ...] = ()
        if stub and not any(check_calls(sa[i]) for i in stub):
            nxt = ops[k + 1] if k + 1 < len(ops) else None
            if nxt is not None and nxt[0] == "equal":
                for i in range(nxt[1], nxt[2]):
                    if _is_code(a[i]) and check_calls(sa[i]):
                        check = tuple(range(nxt[1], i + 1))
                        break
        blocks.append(ExerciseBlock(stub, sol, check))
    return blocks


def merged_notebook(chapter: dict, solutions: dict, *, name: str = "the chapter"
                    ) -> tuple[dict, list[tuple[str, int]]]:
    """One notebook that runs the chapter once and each exercise as hand-out and solution.

    Returns the notebook (``chapter``'s metadata, no outputs) and, per cell, its role
    (:data:`CHAPTER`, :data:`HANDOUT`, :data:`HANDOUT_CHECK`, :data:`SOLUTION`,
    :data:`SOLUTION_CHECK`) and the index of its block in :func:`exercise_blocks` (``-1``
    for a chapter cell).
    """
    blocks = exercise_blocks(chapter, solutions, name=name)
    a, b = chapter["cells"], solutions["cells"]
    starts = {blk.stub[0] if blk.stub else None: blk for blk in blocks}
    additions = [blk for blk in blocks if not blk.stub]
    # a solution-only addition goes after the chapter cell that precedes it in the solutions
    sa, sb = [_source(c) for c in a], [_source(c) for c in b]
    matcher = difflib.SequenceMatcher(a=sa, b=sb, autojunk=False)
    after: dict[int, list[ExerciseBlock]] = {}
    for blk in additions:
        j = blk.solution[0] - 1
        i = next((m.a + (j - m.b) for m in matcher.get_matching_blocks()
                  if m.b <= j < m.b + m.size), -1)
        after.setdefault(i, []).append(blk)
    skip: set[int] = set()
    for blk in blocks:
        skip.update(blk.stub)
        skip.update(blk.check)
        if blk.stub:  # the chapter's other cells of the replaced block (markdown) stay
            skip.update(range(blk.stub[0], blk.stub[-1] + 1))
    cells: list[dict] = []
    roles: list[tuple[str, int]] = []
    index = {id(blk): k for k, blk in enumerate(blocks)}

    def add(cell: dict, role: str, blk: ExerciseBlock | None = None) -> None:
        c = copy.deepcopy(cell)
        if _is_code(c):
            c["outputs"], c["execution_count"] = [], None
        if "id" in c:  # the check cells run twice: each copy keeps a unique id
            c["id"] = f"{c['id']}-{len(cells)}"[:64]
        cells.append(c)
        roles.append((role, -1 if blk is None else index[id(blk)]))

    for i, cell in enumerate(a):
        blk = starts.get(i)
        if blk is not None:
            for s in range(blk.stub[0], blk.stub[-1] + 1):
                add(a[s], HANDOUT, blk)
            for s in blk.check:
                add(a[s], HANDOUT_CHECK, blk)
            for s in blk.solution:
                add(b[s], SOLUTION, blk)
            for s in blk.check:
                add(a[s], SOLUTION_CHECK, blk)
        elif i not in skip:
            add(cell, CHAPTER)
        for extra in after.get(i, []):
            for s in extra.solution:
                add(b[s], SOLUTION, extra)
    nb = {"cells": cells, "metadata": copy.deepcopy(chapter.get("metadata", {})),
          "nbformat": chapter.get("nbformat", 4),
          "nbformat_minor": chapter.get("nbformat_minor", 5)}
    return nb, roles


def _names(source: str) -> tuple[set[str], set[str]]:
    """``(assigned, read before any assignment in the cell)`` names of a code cell."""
    try:
        tree = ast.parse(source)
    except SyntaxError:  # IPython magics: a cell we cannot read is not analysed
        return set(), set()
    stored: set[str] = set()
    loaded: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            (stored if isinstance(node.ctx, ast.Store | ast.Del) else loaded).add(node.id)
        elif isinstance(node, ast.arg):  # a parameter of a function or lambda
            stored.add(node.arg)
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            stored.add(node.name)
    return stored, loaded - stored


def _imported(source: str) -> set[str]:
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return set()
    return {(al.asname or al.name).split(".")[0] for node in ast.walk(tree)
            if isinstance(node, ast.Import | ast.ImportFrom) for al in node.names}


def exercise_state_readers(chapter: dict, solutions: dict, *, name: str = "the chapter"
                           ) -> list[tuple[int, str]]:
    """``(chapter cell, name)`` for every chapter cell after an exercise that reads a name
    the exercise's stub or solution cells assign (imports aside). Empty: in the merged run
    every chapter cell sees what it sees in the hand-out. Cells of later exercises are not
    counted: they run in both roles (a later stub printing an earlier verdict)."""
    blocks = exercise_blocks(chapter, solutions, name=name)
    a, b = chapter["cells"], solutions["cells"]
    exercise_cells = {i for blk in blocks for i in blk.stub}
    found = []
    for blk in blocks:
        assigned: set[str] = set()
        for src in [_source(a[i]) for i in blk.stub] + [_source(b[j]) for j in blk.solution]:
            assigned |= _names(src)[0] - _imported(src)
        end = max(blk.stub + blk.check, default=-1)
        if end < 0:
            continue  # a solution-only addition runs where the solutions notebook runs it
        for i in range(end + 1, len(a)):
            if _is_code(a[i]) and i not in exercise_cells:
                found += [(i, n) for n in sorted(_names(_source(a[i]))[1] & assigned)]
    return found
