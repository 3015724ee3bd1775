"""``acmpc handout``: the folder a teacher gives students.

It holds the chapter notebooks without outputs and without solution cells, the library
(without the teacher's tools), ``data/``, ``environment.txt``, ``pyproject.toml`` (so
``pip install -r environment.txt`` installs the library with its ``-e .`` line) and a short
student README. Nothing from ``notebooks/solutions/`` is copied.
"""

from __future__ import annotations

import json
import shutil
import tempfile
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


#: the file every hand-out carries: only a folder with it may be replaced (``--force``)
MARKER = ".acmpc_handout.json"
#: what students' work in a hand-out folder leaves behind and a rebuild may drop
_REGENERATED = ("__pycache__", ".ipynb_checkpoints", ".egg-info", ".pyc")


def _inside(a: Path, b: Path) -> bool:
    """``a`` is ``b`` or lies inside it (both resolved)."""
    return a == b or a.is_relative_to(b)


def check_handout_target(root: Path, out: Path, *, force: bool = False) -> None:
    """Refuse ``out`` before anything is touched (raises :class:`ACMPCError`).

    ``out`` may not be the course ``root``, lie inside it (its ``notebooks/``, ``data/`` ...)
    or contain it, nor overlap the library being copied or the current folder. A non-empty
    ``out`` is replaced only with ``force`` and only if it carries the hand-out's
    :data:`MARKER` and nothing the hand-out did not write (besides caches).
    """
    target = out.resolve()
    lib = Path(__file__).resolve().parents[1]
    for what, other in (("the course folder", root.resolve()), ("the library", lib)):
        if _inside(target, other):
            raise ACMPCError(f"refusing --out {out}: it is inside {what} {other}; a hand-out "
                             "there would mix with (or, replaced, delete) its files.",
                             term="--out", hint="write the hand-out outside the course, "
                             "e.g. --out ../class")
    for what, other in (("the course folder", root.resolve()), ("the library", lib),
                        ("the current folder", Path.cwd().resolve())):
        if _inside(other, target):
            raise ACMPCError(f"refusing --out {out}: it contains {what} {other}.",
                             term="--out", hint="write the hand-out to a folder of its own, "
                             "e.g. --out ../class")
    if out.exists() and not out.is_dir():
        raise ACMPCError(f"{out} exists and is not a folder.", term="--out")
    if not (out.is_dir() and any(out.iterdir())):
        return
    if not force:
        raise ACMPCError(f"{out} is not empty.", term="--out",
                         hint="choose an empty folder, or pass --force to replace an "
                              "earlier hand-out.")
    marker = out / MARKER
    if not marker.is_file():
        raise ACMPCError(f"refusing to replace {out}: it is not an earlier hand-out (no "
                         f"{MARKER} in it), --force only replaces a hand-out.", term="--out",
                         hint="choose an empty or new folder; move its files away yourself "
                              "if you really mean to reuse it.")
    try:
        written = set(json.loads(marker.read_text(encoding="utf-8"))["files"])
    except (OSError, ValueError, KeyError, TypeError):
        raise ACMPCError(f"refusing to replace {out}: its {MARKER} is unreadable.",
                         term="--out", hint="choose an empty or new folder.") from None
    foreign = sorted(str(p.relative_to(out)) for p in out.rglob("*")
                     if p.is_file() and p.name != MARKER
                     and not any(part.endswith(_REGENERATED) for part in p.parts)
                     and p.relative_to(out).as_posix() not in written)
    if foreign:
        raise ACMPCError(f"refusing to replace {out}: {len(foreign)} file(s) in it were not "
                         f"written by the hand-out, e.g. {foreign[:3]}.", term="--out",
                         hint="move those files away first, or choose a new folder.")


def build_handout(root: Path, out: Path, *, force: bool = False) -> Handout:
    """Write the hand-out of the course folder ``root`` into ``out``.

    Everything is checked before anything is touched (:func:`check_handout_target`: ``out``
    outside the course, empty, or with ``force`` an earlier hand-out carrying
    :data:`MARKER`; the course has chapters). The hand-out is built in a temporary sibling
    folder and renamed into place at the end, so a failed build leaves nothing behind and
    an earlier hand-out stays until the new one is complete. Raises
    :class:`~acmpc_lib.errors.ACMPCError` (or :class:`OSError` when writing fails).
    """
    import nbformat

    out = Path(out)
    check_handout_target(root, out, force=force)
    chapters = chapter_paths(root)  # raises before anything is written if there are none
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.handout-", dir=out.parent))
    try:
        names = _write(root, tmp, chapters, nbformat)
        files = sorted(p.relative_to(tmp).as_posix() for p in tmp.rglob("*") if p.is_file())
        (tmp / MARKER).write_text(json.dumps({"written_by": "acmpc handout", "files": files},
                                             indent=0), encoding="utf-8")
        old = None
        if out.is_dir():
            if any(out.iterdir()):  # an earlier hand-out (checked above): keep until done
                old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
                out.rename(old / "handout")
            else:
                out.rmdir()
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return Handout(out, names, len(files) + 1)


def _write(root: Path, out: Path, chapters: list[Path], nbformat) -> list[str]:
    """Write the hand-out's files into the (new, empty) folder ``out``."""
    (out / "notebooks").mkdir(parents=True, exist_ok=True)
    names = []
    for path in chapters:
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
    return names
