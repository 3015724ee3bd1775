"""``acmpc handout``: the folder a teacher gives students.

It holds the chapter notebooks without outputs and without solution cells, the library
(without the teacher's tools), ``data/``, ``environment.txt``, ``pyproject.toml`` (so
``pip install -r environment.txt`` installs the library with its ``-e .`` line) and a short
student README. Nothing from ``notebooks/solutions/`` is copied.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

from acmpc_lib.course.chapters import chapter_paths, strip_notebook
from acmpc_lib.errors import ACMPCError

#: library parts that are the teacher's, not the student's (relative to acmpc_lib/)
TEACHER_ONLY = ("course", "cli/handout.py", "cli/grade.py", "cli/book.py", "cli/figures.py")

STUDENT_README = """# {title}: the student hand-out

Set up once (Python 3.11, best in a fresh virtual environment
`python3.11 -m venv .venv && . .venv/bin/activate`), then open the chapters:

    pip install -r environment.txt
    jupyter lab notebooks/

Work through the chapters in order. Each exercise is a cell starting with
`# EXERCISE: modify here`; the check right below it tells you in words whether your edit does
what the exercise asks, and gives a hint when it does not. Do not delete the check cells:
your teacher's grader runs them.

Handing in: save the notebook and name the file after yourself and the chapter, e.g.
`alice_07_closed_loop.ipynb` (or write your name into the notebook's metadata field
`acmpc.student`, in JupyterLab: the gear icon on the right, "Notebook metadata").

Chapters: {chapters}.
"""


@dataclass(frozen=True)
class Handout:
    """What :func:`build_handout` wrote: the folder, its chapter notebooks and file count."""

    out: Path
    notebooks: list[str]
    files: int


def _ignore_library(src: Path):
    teacher = {(src / t).resolve() for t in TEACHER_ONLY}

    def ignore(folder: str, names: list[str]) -> set[str]:
        skip = {n for n in names if n in {"__pycache__", ".ipynb_checkpoints"}
                or n.endswith(".pyc")}
        skip |= {n for n in names if (Path(folder) / n).resolve() in teacher}
        return skip

    return ignore


def build_handout(root: Path, out: Path, *, force: bool = False) -> Handout:
    """Write the hand-out of the course folder ``root`` into ``out``.

    Raises :class:`~acmpc_lib.errors.ACMPCError` if ``out`` is a non-empty folder and
    ``force`` is false, or is inside ``root``'s notebooks.
    """
    import nbformat

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ACMPCError(f"{out} exists and is not a folder.")
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise ACMPCError(f"{out} is not empty.",
                             hint="choose an empty folder or pass --force to replace it.")
        if out.resolve() in {root.resolve(), Path.cwd().resolve()} or \
                root.resolve().is_relative_to(out.resolve()):
            raise ACMPCError(f"refusing to replace {out}: it contains the course itself.")
        shutil.rmtree(out)
    (out / "notebooks").mkdir(parents=True, exist_ok=True)
    names = []
    for path in chapter_paths(root):
        nb = strip_notebook(nbformat.read(path, as_version=4), chapter=path.stem)
        nbformat.validate(nb)
        nbformat.write(nb, out / "notebooks" / path.name)
        names.append(path.name)
    lib = Path(__file__).resolve().parents[1]
    shutil.copytree(lib, out / "acmpc_lib", ignore=_ignore_library(lib))
    if (root / "data").is_dir():
        shutil.copytree(root / "data", out / "data",
                        ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("environment.txt", "pyproject.toml", "LICENSE"):
        if (root / name).is_file():
            shutil.copy2(root / name, out / name)
    (out / "README.md").write_text(STUDENT_README.format(
        title="acmpc: approximate constrained MPC of compliant motion",
        chapters=", ".join(n.removesuffix(".ipynb") for n in names)), encoding="utf-8")
    files = sum(1 for p in out.rglob("*") if p.is_file())
    return Handout(out, names, files)
