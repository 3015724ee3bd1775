"""``acmpc grade``: execute submitted notebooks and collect every exercise check's verdict.

Each submission runs in a fresh kernel in its own temporary folder (``TMP/notebooks/NB`` with
a copy of the course's ``data/`` beside it, so relative paths work) with a per-notebook
deadline. The kernel's environment has ``ACMPC_GRADING=1``, so every
:class:`~acmpc_lib.exercises.ExerciseFeedback` publishes its verdict as the JSON mime type
:data:`~acmpc_lib.exercises.FEEDBACK_MIME`; the grader reads only verdicts published by the
exercise's check cell. The chapter notebooks of the course folder (the hand-out) define which
exercises exist, so a deleted check cell is reported, not silently skipped.

nbgrader and otter-grader were considered: nbgrader needs a course database (sqlalchemy,
alembic), the notebook server and its own cell metadata; otter-grader pulls pandas, docker
(python-on-whales) and nbconvert[webpdf] and wants its own question/test format. Both would
replace the checks the chapters already have; nbclient alone runs them.

Students' code runs with the rights of whoever runs the grader. The timeout and the temporary
folder limit accidents, not malice: grade in a throw-away account or container.
"""

from __future__ import annotations

import csv
import html
import json
import re
import shutil
import tempfile
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from acmpc_lib.course.chapters import METADATA_KEY, Chapter, check_calls
from acmpc_lib.course.execute import error_line, execute_notebook, kernel_env
from acmpc_lib.exercises import FEEDBACK_MIME, GRADING_ENV

#: verdicts of one exercise
SOLVED, NOT_YET, ERROR, MISSING = "solved", "not yet", "error", "check cell missing"


@dataclass
class ExerciseResult:
    """The verdict of one exercise: one of ``solved``, ``not yet``, ``error``,
    ``check cell missing``, and the check's message (or what went wrong)."""

    id: str
    title: str
    verdict: str
    message: str


@dataclass
class SubmissionResult:
    """One graded file.

    status: ``ok``, ``cell errors``, ``timeout``, ``kernel died``, ``not a notebook``,
    ``unknown chapter``; score: solved exercises; max_score: exercises of the chapter.
    """

    file: str
    student: str
    chapter: str | None
    status: str
    detail: str
    exercises: dict[str, ExerciseResult] = field(default_factory=dict)
    seconds: float = 0.0

    @property
    def score(self) -> int:
        return sum(e.verdict == SOLVED for e in self.exercises.values())

    @property
    def max_score(self) -> int:
        return len(self.exercises)

    def as_json(self) -> dict:
        why = {} if self.chapter is not None else {"chapter_reason": self.detail}
        return why | {"file": self.file, "student": self.student, "chapter": self.chapter,
                "status": self.status, "detail": self.detail,
                "exercises": {k: {"title": e.title, "verdict": e.verdict, "message": e.message}
                              for k, e in self.exercises.items()},
                "score": self.score, "max_score": self.max_score,
                "seconds": round(self.seconds, 2)}


def _read(path: Path) -> tuple[dict | None, str]:
    """The notebook at ``path`` (validated), or ``None`` and why not."""
    import nbformat

    try:
        nb = nbformat.read(path, as_version=4)
        nbformat.validate(nb)
    except Exception as exc:  # noqa: BLE001 - anything unreadable is "not a notebook"
        msg = str(exc).strip().splitlines()
        return None, f"{type(exc).__name__}: {msg[0] if msg else ''}"[:300]
    return nb, ""


def _chapter_of(path: Path, nb: dict | None, chapters: list[Chapter]) -> Chapter | None:
    meta = (nb or {}).get("metadata", {}).get(METADATA_KEY, {}) if nb else {}
    by_stem = {c.stem: c for c in chapters}
    if isinstance(meta, dict) and meta.get("chapter") in by_stem:
        return by_stem[meta["chapter"]]
    for c in chapters:
        if c.stem in path.stem:
            return c
    m = re.search(r"(?<!\d)(\d\d)(?!\d)", path.stem)
    if m:
        hits = [c for c in chapters if c.number == m.group(1)]
        if len(hits) == 1:
            return hits[0]
    return None


def student_name(path: Path, nb: dict | None, chapter: Chapter | None) -> str:
    """The student: the hand-out's metadata field ``acmpc.student`` if filled in, else the
    file name without the chapter name (``alice_07_closed_loop.ipynb`` -> ``alice``), else the
    folder name (``alice/07_closed_loop.ipynb`` -> ``alice``)."""
    meta = (nb or {}).get("metadata", {}).get(METADATA_KEY, {}) if nb else {}
    if isinstance(meta, dict) and str(meta.get("student", "")).strip():
        return str(meta["student"]).strip()
    stem = path.stem.replace(chapter.stem, "") if chapter is not None else path.stem
    stem = stem.strip(" _-.")
    return stem or path.parent.name or path.stem


def _verdicts(nb: dict) -> dict[int, list[dict]]:
    """Cell index -> the JSON verdicts its outputs published, in order."""
    found: dict[int, list[dict]] = {}
    for i, cell in enumerate(nb["cells"]):
        for out in cell.get("outputs", []) if cell["cell_type"] == "code" else []:
            payload = out.get("data", {}).get(FEEDBACK_MIME)
            if isinstance(payload, str):
                try:
                    payload = json.loads(payload)
                except ValueError:
                    payload = None
            if isinstance(payload, dict):
                found.setdefault(i, []).append(payload)
    return found


def _exercise_results(chapter: Chapter, nb: dict, run_status: str, run_detail: str,
                      stopped_at: int | None) -> dict[str, ExerciseResult]:
    verdicts = _verdicts(nb)
    results = {}
    for spec in chapter.exercises:
        cells = [i for i, c in enumerate(nb["cells"])
                 if c["cell_type"] == "code" and spec.check in check_calls(c["source"])]
        if not cells:
            results[spec.id] = ExerciseResult(spec.id, spec.title, MISSING,
                                              f"no cell calls {spec.check}(...): the check cell "
                                              "was deleted or its call edited away.")
            continue
        mine = [v for i in cells for v in verdicts.get(i, []) if str(v.get("id")) == spec.id]
        if mine:
            v = mine[-1]
            results[spec.id] = ExerciseResult(spec.id, spec.title,
                                              SOLVED if v.get("solved") is True else NOT_YET,
                                              str(v.get("message", "")))
            continue
        errors = [error_line(o) for i in cells for o in nb["cells"][i].get("outputs", [])
                  if o.get("output_type") == "error"]
        if errors:
            msg = f"the check cell raised {errors[-1]}"
        elif stopped_at is not None and all(i >= stopped_at for i in cells):
            msg = f"the check cell did not run: the notebook {run_detail}."
        else:
            msg = f"the check cell gave no verdict ({run_status}: {run_detail})."
        results[spec.id] = ExerciseResult(spec.id, spec.title, ERROR, msg[:500])
    return results


def grade_file(path: Path, chapters: list[Chapter], course_root: Path, *,
               timeout: float) -> SubmissionResult:
    """Grade one submitted file (never raises for a bad submission)."""
    nb, why = _read(path)
    chapter = _chapter_of(path, nb, chapters)
    student = student_name(path, nb, chapter)
    name = chapter.stem if chapter else None

    def every_exercise(verdict: str, msg: str) -> dict[str, ExerciseResult]:
        if chapter is None or not chapter.exercises:
            return {"*": ExerciseResult("*", "whole submission", verdict, msg)}
        return {e.id: ExerciseResult(e.id, e.title, verdict, msg) for e in chapter.exercises}

    if nb is None:
        msg = f"not a notebook: {why}"
        return SubmissionResult(str(path), student, name, "not a notebook", msg,
                                every_exercise(ERROR, msg))
    if chapter is None:
        msg = ("unknown chapter: name the file after its chapter (e.g. alice_07_closed_loop"
               ".ipynb) or keep the hand-out's metadata field acmpc.chapter.")
        return SubmissionResult(str(path), student, None, "unknown chapter", msg,
                                every_exercise(ERROR, msg))
    with tempfile.TemporaryDirectory(prefix="acmpc-grade-") as tmp:
        work = Path(tmp) / "notebooks"
        work.mkdir()
        if (course_root / "data").is_dir():
            shutil.copytree(course_root / "data", Path(tmp) / "data")
        env = kernel_env({GRADING_ENV: "1", "MPLBACKEND": "Agg"})
        run = execute_notebook(nb, work, timeout=timeout, env=env)
    exercises = _exercise_results(chapter, run.nb, run.status, run.detail, run.stopped_at)
    return SubmissionResult(str(path), student, chapter.stem, run.status, run.detail,
                            exercises, run.seconds)


def expand(submissions: list[str]) -> list[Path]:
    """Files from the command line; a folder stands for the ``*.ipynb`` inside it."""
    files: list[Path] = []
    for s in submissions:
        p = Path(s)
        files.extend(sorted(p.rglob("*.ipynb")) if p.is_dir() else [p])
    return files


def write_gradebook(results: list[SubmissionResult], path: Path) -> None:
    """CSV, one row per student and exercise."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["student", "file", "chapter", "exercise", "title", "verdict", "message",
                    "status"])
        for r in results:
            for e in r.exercises.values():
                w.writerow([r.student, r.file, r.chapter or "", e.id, e.title, e.verdict,
                            e.message, r.status])


_ICON = {SOLVED: "✅", NOT_YET: "⏳", ERROR: "❌", MISSING: "❓"}


def write_feedback(results: list[SubmissionResult], folder: Path) -> dict[str, Path]:
    """One markdown and one HTML file per student; returns student -> markdown path."""
    folder.mkdir(parents=True, exist_ok=True)
    by_student: dict[str, list[SubmissionResult]] = {}
    for r in results:
        by_student.setdefault(r.student, []).append(r)
    written = {}
    for student, subs in by_student.items():
        md = [f"# Feedback for {student}", ""]
        body = [f"<h1>Feedback for {html.escape(student)}</h1>"]
        for r in subs:
            head = f"{r.chapter or Path(r.file).name}: {r.score}/{r.max_score} solved"
            md += [f"## {head}", "", f"File `{Path(r.file).name}`, run: {r.status} "
                   f"({r.detail}).", ""]
            body += [f"<h2>{html.escape(head)}</h2>",
                     f"<p>File <code>{html.escape(Path(r.file).name)}</code>, run: "
                     f"{html.escape(r.status)} ({html.escape(r.detail)}).</p>", "<ul>"]
            for e in r.exercises.values():
                md.append(f"- {_ICON.get(e.verdict, '')} **Exercise {e.id} {e.title}** "
                          f"({e.verdict}): {e.message}")
                body.append(f"<li>{_ICON.get(e.verdict, '')} <b>Exercise "
                            f"{html.escape(e.id)} {html.escape(e.title)}</b> "
                            f"({html.escape(e.verdict)}): {html.escape(e.message)}</li>")
            md.append("")
            body.append("</ul>")
        safe = re.sub(r"[^\w.-]+", "_", student) or "student"
        (folder / f"{safe}.md").write_text("\n".join(md), encoding="utf-8")
        (folder / f"{safe}.html").write_text(
            "<!doctype html><html><head><meta charset='utf-8'><title>Feedback "
            f"{html.escape(student)}</title></head><body>" + "\n".join(body) + "</body></html>",
            encoding="utf-8")
        written[student] = folder / f"{safe}.md"
    return written


def summary(results: list[SubmissionResult]) -> dict:
    """Counts over all submissions."""
    verdicts = Counter(e.verdict for r in results for e in r.exercises.values())
    return {"submissions": len(results),
            "students": len({r.student for r in results}),
            "status": dict(Counter(r.status for r in results)),
            "verdicts": dict(verdicts),
            "solved": sum(r.score for r in results),
            "exercises": sum(r.max_score for r in results)}
