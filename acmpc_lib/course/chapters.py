"""Chapter notebooks of a course folder and the exercises each defines.

A course folder (the repository or a hand-out) has ``notebooks/NN_name.ipynb`` chapters.
An exercise is a markdown line starting with ``Exercise N.M`` (as a heading or in bold)
followed, before the next exercise, by a code cell that calls a ``check_...(...)`` function:
that call is the exercise's *check cell*.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from acmpc_lib.errors import ACMPCError

#: cell tags whose cells never reach a hand-out or the course website
SOLUTION_TAGS = frozenset({"solution", "solutions", "hide-solution", "remove-in-handout"})
#: the notebook metadata key the hand-out reserves: ``{"chapter": stem, "student": ""}``
METADATA_KEY = "acmpc"

_EXERCISE_RE = re.compile(r"^\s*(?:#+\s*|\*\*)?Exercise\s+(\d+\.\d+)\s*[:.]?\s*(.*?)(?:\*\*.*)?$",
                          re.MULTILINE)
_CHECK_CALL_RE = re.compile(r"(?<![\w.])(?<!def )(check_\w+)\s*\(")


@dataclass(frozen=True)
class ExerciseSpec:
    """One exercise of a chapter.

    id: ``"7.1"``; title: the heading text after the number; check: the check function's
    name (``"check_compliant_horizon"``); cell: index of the check cell in the chapter.
    """

    id: str
    title: str
    check: str
    cell: int


@dataclass(frozen=True)
class Chapter:
    """A chapter notebook: ``stem`` like ``"07_closed_loop"``, its path and exercises."""

    stem: str
    path: Path
    exercises: tuple[ExerciseSpec, ...] = field(default_factory=tuple)

    @property
    def number(self) -> str:
        """The two-digit chapter number, e.g. ``"07"``."""
        return self.stem[:2]


def find_root(arg: str | None = None) -> Path:
    """The course folder: ``arg``, else the current folder if it has ``notebooks/``, else the
    repository this library lives in."""
    if arg:
        root = Path(arg)
        if not (root / "notebooks").is_dir():
            raise ACMPCError(f"{root} has no notebooks/ folder.",
                             hint="pass the repository root or a hand-out folder.")
        return root
    if (Path.cwd() / "notebooks").is_dir():
        return Path.cwd()
    return Path(__file__).resolve().parents[2]


def chapter_paths(root: Path, only: list[str] | None = None) -> list[Path]:
    """The chapter notebooks ``notebooks/NN_*.ipynb`` of the course folder ``root`` (``only``:
    numbers or name fragments, e.g. ``["01", "07"]``)."""
    return notebook_paths(root / "notebooks", only)


def notebook_paths(folder: Path, only: list[str] | None = None) -> list[Path]:
    """The chapter notebooks ``NN_*.ipynb`` in ``folder`` itself (see :func:`chapter_paths`);
    every entry of ``only`` must match a chapter."""
    paths = sorted(Path(folder).glob("[0-9][0-9]_*.ipynb"))
    if only and paths:
        unknown = [o for o in only if not any(o in p.name for p in paths)]
        if unknown:  # never dropped silently: a typo would just run fewer chapters
            raise ACMPCError(f"no chapter in {folder} matches {unknown} (of --only "
                             f"{' '.join(only)}).",
                             hint=f"the chapters are {', '.join(p.stem for p in paths)}.")
        paths = [p for p in paths if any(o in p.name for o in only)]
    if not paths:
        raise ACMPCError(f"no chapter notebooks found in {folder}"
                         + (f" matching {only}" if only else "") + ".",
                         hint="run from the repository root or pass the course folder.")
    return paths


def is_solution_cell(cell: dict) -> bool:
    """True for a cell tagged as a solution (see :data:`SOLUTION_TAGS`)."""
    tags = set(cell.get("metadata", {}).get("tags", []))
    return bool(tags & SOLUTION_TAGS)


def check_calls(source: str) -> list[str]:
    """Names of the ``check_*`` functions called (not defined) in a code cell."""
    return _CHECK_CALL_RE.findall(source)


def exercise_specs(nb: dict) -> tuple[ExerciseSpec, ...]:
    """The exercises of a notebook, in order (see the module docstring)."""
    specs: list[ExerciseSpec] = []
    pending: tuple[str, str] | None = None
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "markdown":
            found = _EXERCISE_RE.findall(cell["source"])
            if found:
                ex_id, title = found[-1]
                pending = (ex_id, title.strip().rstrip("*").strip())
        elif cell["cell_type"] == "code" and pending is not None:
            calls = check_calls(cell["source"])
            if calls:
                specs.append(ExerciseSpec(pending[0], pending[1], calls[0], i))
                pending = None
    return tuple(specs)


_OBJECTIVES_RE = re.compile(r"\*\*(?:After this chapter you can|Learning objectives)"
                            r"[^*]*\*\*:?\s*\n((?:[ \t]*[*-][ \t].*\n?(?:[ \t]+\S.*\n?)*)+)",
                            re.IGNORECASE)


def learning_objectives(nb: dict) -> list[str]:
    """The bullet list under "**After this chapter you can**" in the chapter's first markdown
    cells (each chapter states its own objectives; one bullet, continuation lines joined)."""
    for cell in nb["cells"][:3]:
        if cell["cell_type"] != "markdown":
            continue
        m = _OBJECTIVES_RE.search(cell["source"] + "\n")
        if m:
            items = re.split(r"\n[ \t]*[*-][ \t]", "\n" + m.group(1).strip("\n"))
            return [" ".join(i.split()).rstrip(";.") for i in items if i.strip()]
    return []


def load_chapters(root: Path, only: list[str] | None = None) -> list[Chapter]:
    """Every chapter of ``root`` with its exercises."""
    import nbformat

    chapters = []
    for path in chapter_paths(root, only):
        nb = nbformat.read(path, as_version=4)
        chapters.append(Chapter(path.stem, path, exercise_specs(nb)))
    return chapters


def strip_notebook(nb: dict, *, chapter: str | None = None) -> dict:
    """Remove outputs, execution counts, solution cells and widget state (in place).

    With ``chapter`` the reserved metadata ``{"acmpc": {"chapter": ..., "student": ""}}`` is
    set, so a student can write their name into the notebook's metadata.
    """
    nb["cells"] = [c for c in nb["cells"] if not is_solution_cell(c)]
    for cell in nb["cells"]:
        if cell["cell_type"] == "code":
            cell["outputs"] = []
            cell["execution_count"] = None
        cell.get("metadata", {}).pop("execution", None)
    nb["metadata"].pop("widgets", None)
    if chapter is not None:
        nb["metadata"][METADATA_KEY] = {"chapter": chapter, "student": ""}
    return nb
