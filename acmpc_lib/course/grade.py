"""``acmpc grade``: execute submitted notebooks, each in its own sandbox, and grade every
exercise with the grader's own copy of its check.

Each submission runs in a fresh kernel started by :mod:`acmpc_lib.course.sandbox`
(bubblewrap where it works: no network, no view of the course, the other submissions, the
gradebook or the grader; resource limits everywhere) in a private folder with a hard
whole-notebook deadline. The kernel's environment has ``ACMPC_GRADING=1``, so every
:class:`~acmpc_lib.exercises.ExerciseFeedback` publishes the JSON mime type
:data:`~acmpc_lib.exercises.FEEDBACK_MIME`; a check decorated with
:func:`~acmpc_lib.exercises.handover` adds its inputs as plain JSON. The grader never believes
the kernel's verdict: it decodes the answer the check cell handed over and runs the course's
check (``acmpc_lib.exercises.chNN`` or the course folder's ``checks/*.py``) on it in this
process. A verdict output that disagrees with the grader's is flagged. The chapter notebooks
of the course folder (the hand-out) define which exercises exist, so a deleted check cell is
reported, not silently skipped.

nbgrader and otter-grader were considered: nbgrader needs a course database (sqlalchemy,
alembic), the notebook server and its own cell metadata; otter-grader pulls pandas, docker
(python-on-whales) and nbconvert[webpdf] and wants its own question/test format. Both would
replace the checks the chapters already have; nbclient alone runs them.

What the sandbox prevents and what it does not: README, "Grading".
"""

from __future__ import annotations

import csv
import html
import json
import os
import re
import secrets
import shutil
import tempfile
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from acmpc_lib.course.chapters import METADATA_KEY, Chapter, check_calls
from acmpc_lib.course.execute import error_line, execute_notebook, library_root
from acmpc_lib.course.sandbox import Limits, Sandbox, bwrap_problem
from acmpc_lib.errors import ACMPCError
from acmpc_lib.exercises import (
    FEEDBACK_MIME,
    GRADER_SEED_ENV,
    GRADING_ENV,
    AnswerEncodingError,
    ExerciseFeedback,
    decode_answer,
)

#: verdicts of one exercise (``unverified``: the grader cannot re-run the check, scores 0)
SOLVED, NOT_YET, ERROR, MISSING = "solved", "not yet", "error", "check cell missing"
UNVERIFIED = "unverified"


@dataclass
class ExerciseResult:
    """The verdict of one exercise: one of ``solved``, ``not yet``, ``error``,
    ``check cell missing``, and the check's message (or what went wrong)."""

    id: str
    title: str
    verdict: str
    message: str
    #: why the submission looks tampered with ("": nothing), e.g. a forged verdict output
    flag: str = ""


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
                "exercises": {k: {"title": e.title, "verdict": e.verdict, "message": e.message,
                                  "flag": e.flag} for k, e in self.exercises.items()},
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


_CHECK_MODULES: dict[Path, list] = {}


def _check_modules(chapter: Chapter, course_root: Path) -> list:
    """The modules that define a chapter's checks, in the grader's own process: the
    library's ``acmpc_lib.exercises.chNN`` and the course's own ``checks/*.py`` (a teacher's
    extra exercises; the kernel imports them from the same read-only folder)."""
    import importlib
    import importlib.util

    mods = []
    try:
        mods.append(importlib.import_module(f"acmpc_lib.exercises.ch{chapter.number}"))
    except ImportError:
        pass
    folder = (course_root / "checks").resolve()
    if folder not in _CHECK_MODULES:
        loaded = []
        for f in sorted(folder.glob("*.py")) if folder.is_dir() else []:
            name = f"acmpc_course_checks_{abs(hash(str(folder)))}_{f.stem}"
            spec = importlib.util.spec_from_file_location(name, f)
            if spec is None or spec.loader is None:
                continue
            mod = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(mod)
            loaded.append(mod)
        _CHECK_MODULES[folder] = loaded
    return mods + _CHECK_MODULES[folder]


def check_function(chapter: Chapter, name: str, course_root: Path):
    """The course's check ``name`` of ``chapter`` (``None``: no module defines it)."""
    for mod in _check_modules(chapter, course_root):
        fn = getattr(mod, name, None)
        if callable(fn):
            return fn
    return None


def _claim(v: dict) -> str:
    said = "solved" if v.get("solved") is True else "not yet"
    return f"{said} ({str(v.get('message', ''))[:120]})"


def _grader_verdict(fn, answer: dict, seed: int | None = None) -> tuple[str, str]:
    """Decode ``answer`` (plain JSON from the kernel) and run the bare check on it here (its
    ``judge`` for a check split by :func:`~acmpc_lib.exercises.judged_by`). Decoding
    rebuilds library objects and recomputes plans, trajectories and shooting curves in this
    process, within the bounds of :mod:`acmpc_lib.exercises.objects`.

    ``seed``: the grader's seed of this submission (``None``: none was given to the kernel).
    A check on a student's function with hidden inputs (``fn.seeded``) counts only an answer
    computed for that seed, and its judge draws the inputs from ``seed`` itself."""
    if "unencodable" in answer:
        return NOT_YET, ("the check's input has no plain-data form, so the grader could not "
                         f"check it: {answer['unencodable']}.")
    try:
        named = answer.get("kwargs", {})
        if not isinstance(answer.get("args", []), list) or not isinstance(named, dict) or \
                not all(isinstance(k, str) for k in named):
            raise AnswerEncodingError("args must be a list and kwargs a mapping by name")
        # one decode for both: equal objects in args and kwargs become one object
        args, kwargs = decode_answer([answer.get("args", []),
                                      {"$dict": [[k, v] for k, v in named.items()]}])
    except AnswerEncodingError as exc:
        return ERROR, f"the answer that reached the grader is malformed: {exc}"
    if getattr(fn, "seeded", False):
        claimed = kwargs.get("seed")
        if not (claimed is None and seed is None or type(claimed) is int and claimed == seed):
            said = ("the fixed inputs of the check (it ran outside a grading kernel)"
                    if claimed is None else "inputs drawn from another seed")
            return NOT_YET, (f"the answer was computed for other inputs than the grader chose: "
                             f"for {said}. Run the check cell unchanged, and leave the "
                             "environment of the kernel alone.")
        kwargs["seed"] = seed
    bare = getattr(fn, "judge", None) or getattr(fn, "__wrapped__", fn)
    try:
        fb = bare(*args, **kwargs)
    except Exception as exc:  # noqa: BLE001 - a check raising on an answer is the answer's verdict
        return ERROR, f"the check raised {type(exc).__name__}: {exc}"[:500]
    if not isinstance(fb, ExerciseFeedback):
        return ERROR, f"the course's {fn.__name__} returned no feedback"
    return (SOLVED if fb.solved else NOT_YET), fb.message


#: seconds the grader's own re-check of one exercise may take. Decoding an answer rebuilds
#: problems and re-solves plans or re-runs closed loops; the size caps of
#: :mod:`acmpc_lib.exercises.objects` keep one re-check to tens of seconds on a slow machine
#: (the course's exercises take about one), so a minute is only passed by a runaway check
#: (e.g. a course's own ``checks/*.py``). Past it the re-check is killed, the exercise graded
#: ``error``.
RECHECK_TIMEOUT_S = 60.0
#: seconds the re-check child may take to import the chapter's checks and say it is ready
#: (about 2 s, during the notebook's run; a minute means a machine in trouble)
RECHECK_START_TIMEOUT_S = 60.0


class Rechecker:
    """The child process (:mod:`acmpc_lib.course.recheck`) that re-checks one submission's
    handed-over answers with a deadline per exercise.

    Created when the notebook starts, so the child's imports (the chapter's check modules,
    about 2 s) overlap the notebook's run; :meth:`verdicts` then sends the answers and waits at
    most ``timeout_s`` [s] for each verdict (and ``start_timeout_s`` for the child to be
    ready). A re-check
    past its deadline is killed and graded ``error``; the exercises after it get a fresh child.
    Use as a context manager (the child is killed on exit)."""

    def __init__(self, chapter: Chapter, course_root: Path, timeout_s: float,
                 start_timeout_s: float = RECHECK_START_TIMEOUT_S) -> None:
        self.chapter, self.course_root, self.timeout_s = chapter, course_root, float(timeout_s)
        self.start_timeout_s = float(start_timeout_s)
        self._proc = None
        self._lines = None
        self._stderr = None
        self._start()

    def _start(self) -> None:
        import queue
        import subprocess
        import sys
        import threading

        from acmpc_lib.course.execute import ONE_THREAD, kernel_env

        self._stderr = tempfile.TemporaryFile()
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "acmpc_lib.course.recheck"], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=self._stderr, env=kernel_env(ONE_THREAD),
            text=True, encoding="utf-8", start_new_session=True)
        self._proc.stdin.write(json.dumps({"chapter": self.chapter.stem,
                                           "course_root": str(self.course_root)}) + "\n")
        self._proc.stdin.flush()
        lines: queue.Queue = queue.Queue()

        def read(stream=self._proc.stdout, lines=lines) -> None:
            for line in stream:
                lines.put(line)
            lines.put(None)

        threading.Thread(target=read, daemon=True).start()
        self._lines = lines

    def _next(self, timeout_s: float) -> dict | None:
        """The child's next message, ``None`` past ``timeout_s`` [s], ``{}`` when it died."""
        import queue

        try:
            line = self._lines.get(timeout=timeout_s)
        except queue.Empty:
            return None
        if line is None:
            return {}
        try:
            msg = json.loads(line)
        except ValueError:
            return {}
        return msg if isinstance(msg, dict) else {}

    def _why_dead(self) -> str:
        self._kill()
        self._stderr.seek(0)
        tail = self._stderr.read()[-2000:].decode("utf-8", "replace").strip().splitlines()
        code = self._proc.returncode
        return f"exit code {code}" + (f": {tail[-1][:200]}" if tail else "")

    def verdicts(self, jobs: list[tuple[str, dict]], seed: int | None
                 ) -> list[tuple[str, str]]:
        """``(verdict, message)`` of each ``(check name, answer)`` job, in order."""
        out: list[tuple[str, str]] = []
        while len(out) < len(jobs):
            if self._proc is None:
                self._start()
            ready = self._next(self.start_timeout_s)
            if not ready or not ready.get("ready"):
                why = (f"did not start within {self.start_timeout_s:g} s" if ready is None else
                       f"failed to start ({self._why_dead()})")
                self.close()
                return out + [(ERROR, f"the grader's re-check process {why}; the answer "
                                      "could not be checked.")] * (len(jobs) - len(out))
            rest = jobs[len(out):]
            try:
                self._proc.stdin.write(json.dumps({"seed": seed, "jobs": [
                    {"check": name, "answer": answer} for name, answer in rest]}) + "\n")
                self._proc.stdin.flush()
            except OSError:
                pass  # the child died: the next message says so
            for _ in rest:
                msg = self._next(self.timeout_s)
                if msg and isinstance(msg.get("verdict"), str):
                    out.append((msg["verdict"], str(msg.get("message", ""))))
                    continue
                if msg is None:
                    out.append((ERROR, f"the grader's re-check of this answer did not finish "
                                       f"within its deadline of {self.timeout_s:g} s "
                                       "(RECHECK_TIMEOUT_S) and was stopped."))
                else:
                    out.append((ERROR, "the grader's re-check process died on this answer "
                                       f"({self._why_dead()})."))
                self.close()
                self._proc = None
                break
        return out

    def _kill(self) -> None:
        """Kill the child and anything it started (its own session), then reap it."""
        import signal

        proc = self._proc
        if proc is None:
            return
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                proc.kill()
        proc.wait(timeout=10)
        try:  # the reader thread ends on its own at the end of stdout
            proc.stdin.close()
        except OSError:
            pass

    def close(self) -> None:
        """Kill the child if it still runs and release its files."""
        self._kill()
        if self._stderr is not None:
            self._stderr.close()

    def __enter__(self) -> Rechecker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _in_process(chapter: Chapter, course_root: Path):
    """A verifier that re-checks in this process (no deadline): for callers without a
    :class:`Rechecker`."""
    def verify(jobs: list[tuple[str, dict]], seed: int | None) -> list[tuple[str, str]]:
        return [_grader_verdict(check_function(chapter, name, course_root), answer, seed)
                for name, answer in jobs]
    return verify


def _exercise_results(chapter: Chapter, nb: dict, run_status: str, run_detail: str,
                      stopped_at: int | None, course_root: Path, *, seed: int | None = None,
                      verify=None) -> dict[str, ExerciseResult]:
    """Every exercise's verdict, computed by the grader from the answers the kernel handed
    over; the kernel's own verdict outputs only raise flags when they disagree.

    seed: the grader's seed given to the kernel; verify: ``verify(jobs, seed)`` re-checks the
    ``(check name, answer)`` jobs (default: in this process, without a deadline;
    :func:`grade_file` passes :meth:`Rechecker.verdicts`)."""
    verdicts = _verdicts(nb)
    found = {}
    for spec in chapter.exercises:
        cells = [i for i, c in enumerate(nb["cells"])
                 if c["cell_type"] == "code" and spec.check in check_calls(c["source"])]

        def answers_of(i: int, spec=spec) -> list[dict]:
            return [v["answer"] for v in verdicts.get(i, []) if str(v.get("id")) == spec.id
                    and isinstance(v.get("answer"), dict)
                    and v["answer"].get("check") == spec.check]

        # the exercise's answer is the first check cell's (later cells may call the check on
        # other inputs, e.g. a solution's asserts)
        answers = next((a for a in map(answers_of, cells) if a), [])
        fn = check_function(chapter, spec.check, course_root) if cells else None
        found[spec.id] = (cells, answers, fn)
    jobs = [(spec.id, spec.check, found[spec.id][1][-1]) for spec in chapter.exercises
            if found[spec.id][0] and found[spec.id][1] and found[spec.id][2] is not None
            and getattr(found[spec.id][2], "handover", False)]
    verify = verify or _in_process(chapter, course_root)
    rechecked = dict(zip([j[0] for j in jobs],
                         verify([(name, answer) for _, name, answer in jobs], seed),
                         strict=True))
    results = {}
    for spec in chapter.exercises:
        cells, answers, fn = found[spec.id]
        if not cells:
            results[spec.id] = ExerciseResult(spec.id, spec.title, MISSING,
                                              f"no cell calls {spec.check}(...): the check cell "
                                              "was deleted or its call edited away.")
            continue
        claims = [v for vs in verdicts.values() for v in vs if str(v.get("id")) == spec.id]
        mine = [v for i in cells for v in verdicts.get(i, []) if str(v.get("id")) == spec.id]
        flags = []
        if fn is None or not getattr(fn, "handover", False):
            what = (f"the course defines no {spec.check}" if fn is None else
                    f"{spec.check}'s inputs are library objects with no plain-data hand-over yet")
            said = f" The notebook's own output said: {_claim(mine[-1])}." if mine else ""
            result = ExerciseResult(spec.id, spec.title, UNVERIFIED,
                                    f"the grader cannot re-run this check ({what}), and it "
                                    f"does not count verdicts computed in the student's "
                                    f"kernel.{said}"[:500])
        elif answers:
            verdict, msg = rechecked[spec.id]
            if len({json.dumps(a, sort_keys=True) for a in answers}) > 1:
                flags.append(f"the check cell handed over {len(answers)} different answers "
                             "(the last one was graded)")
            result = ExerciseResult(spec.id, spec.title, verdict, msg[:500])
        else:
            errors = [error_line(o) for i in cells for o in nb["cells"][i].get("outputs", [])
                      if o.get("output_type") == "error"]
            if errors:
                msg = f"the check cell raised {errors[-1]}"
            elif stopped_at is not None and all(i >= stopped_at for i in cells):
                msg = f"the check cell did not run: the notebook {run_detail}."
            elif mine:
                msg = (f"the check cell's output carries no answer for the grader: its "
                       f"{spec.check} is not the course's (replaced or redefined?).")
            else:
                msg = f"the check cell gave no verdict ({run_status}: {run_detail})."
            result = ExerciseResult(spec.id, spec.title, ERROR, msg[:500])
        # a "solved" output without an answer (published by hand, or by a replaced check), or
        # with the graded answer (a patched check), disagrees; one on other inputs is a call
        graded = json.dumps(answers[-1], sort_keys=True) if answers else None
        forged = [v for v in claims if v.get("solved") is True and (
            not isinstance(v.get("answer"), dict)
            or json.dumps(v["answer"], sort_keys=True) == graded)]
        if forged and result.verdict not in (SOLVED, UNVERIFIED):
            flags.append(f"the notebook's own output claims solved, the grader's check says "
                         f"{result.verdict}")
        result.flag = "; ".join(flags)
        results[spec.id] = result
    return results


#: statuses of a run that hit one of the sandbox's limits (instead of ``cell errors``)
MEMORY_LIMIT, PROCESS_LIMIT = "memory limit", "process limit"


def _limit_hit(nb: dict, limits: Limits) -> tuple[str, str] | None:
    """``(status, detail)`` when a cell failed on the memory or the process limit."""
    for i, cell in enumerate(nb["cells"]):
        for o in cell.get("outputs", []) if cell["cell_type"] == "code" else []:
            if o.get("output_type") != "error":
                continue
            name, value = str(o.get("ename", "")), str(o.get("evalue", ""))
            if "MemoryError" in name:
                return MEMORY_LIMIT, (f"cell {i} ran out of memory (limit {limits.memory_mb} "
                                      f"MiB of address space): {error_line(o)}"[:300])
            if name == "BlockingIOError" or "Resource temporarily unavailable" in value:
                return PROCESS_LIMIT, (f"cell {i} could not start a process or thread (limit "
                                       f"{limits.processes}): {error_line(o)}"[:300])
    return None


def grade_file(path: Path, chapters: list[Chapter], course_root: Path, *,
               timeout: float, limits: Limits | None = None,
               sandbox: bool | None = None,
               recheck_timeout: float = RECHECK_TIMEOUT_S, slot: int = 0) -> SubmissionResult:
    """Grade one submitted file (never raises for a bad submission).

    limits: the kernel's resource limits (default :class:`Limits`); sandbox: run the kernel
    in bubblewrap (``None``: whenever :func:`~acmpc_lib.course.sandbox.bwrap_problem` finds
    none; ``True`` where it does is an error); recheck_timeout: the deadline [s] of the
    grader's re-check of each exercise (:class:`Rechecker`); slot: which of the submissions
    graded at the same time this is (``0 .. jobs-1``: each gets its own sandbox user).

    The kernel gets a fresh secret seed (``secrets.randbits(63)``) in
    :data:`~acmpc_lib.exercises.GRADER_SEED_ENV`: the checks on a student's function draw
    hidden inputs from it, and the grader's judges draw them again from the same seed."""
    limits = limits or Limits()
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
    use_bwrap = bwrap_problem() is None if sandbox is None else sandbox
    if use_bwrap and bwrap_problem() is not None:
        raise ACMPCError(f"cannot sandbox the submissions: {bwrap_problem()}.")
    data = course_root / "data"
    checks = course_root / "checks"
    box = Sandbox(limits, use_bwrap, library_root() / "acmpc_lib",
                  data.resolve() if data.is_dir() else None,
                  checks.resolve() if checks.is_dir() else None, timeout, slot)
    with tempfile.TemporaryDirectory(prefix="acmpc-grade-") as tmp:
        work = Path(tmp) / "notebooks"
        work.mkdir()
        shutil.copyfile(path, work / path.name)
        if not use_bwrap and data.is_dir():
            shutil.copytree(data, Path(tmp) / "data")
        seed = secrets.randbits(63)
        env = box.kernel_env(work, {GRADING_ENV: "1", GRADER_SEED_ENV: str(seed),
                                    "MPLBACKEND": "Agg"})
        with Rechecker(chapter, course_root, recheck_timeout) as rechecker:
            run = execute_notebook(nb, work, timeout=timeout, env=env,
                                   kernel_prefix=lambda sockets: box.prefix(work, sockets, env))
            status, detail = run.status, run.detail
            hit = _limit_hit(run.nb, limits) if status in ("cell errors", "kernel died") \
                else None
            if hit:
                status, detail = hit
            exercises = _exercise_results(chapter, run.nb, status, detail, run.stopped_at,
                                          course_root, seed=seed, verify=rechecker.verdicts)
    return SubmissionResult(str(path), student, chapter.stem, status, detail, exercises,
                            run.seconds)


def expand(submissions: list[str]) -> list[Path]:
    """Files from the command line, each once; a folder stands for the ``*.ipynb`` inside it.
    Jupyter's autosaves (``.ipynb_checkpoints/``, ``*-checkpoint.ipynb``) are not
    submissions; a file named twice (or by a folder and by name) is graded once."""
    files: list[Path] = []
    seen: set[Path] = set()
    for s in submissions:
        p = Path(s)
        for f in sorted(p.rglob("*.ipynb")) if p.is_dir() else [p]:
            if ".ipynb_checkpoints" in f.parts or f.name.endswith("-checkpoint.ipynb"):
                continue
            key = f.resolve()
            if key not in seen:
                seen.add(key)
                files.append(f)
    return files


#: the gradebook's columns, one row per student and exercise
COLUMNS = ["student", "file", "chapter", "exercise", "title", "verdict", "message", "status",
           "detail", "flag"]


def csv_safe(value: object) -> str:
    """A CSV cell a spreadsheet shows as text: a leading ``=``, ``+``, ``-``, ``@``, tab or
    carriage return (a formula, e.g. ``=HYPERLINK(...)`` in a student's name) gets a ``'``."""
    text = str(value)
    return "'" + text if text[:1] in ("=", "+", "-", "@", "\t", "\r") else text


def _unsafe(text: str) -> str:
    return text[1:] if text[:1] == "'" and text[1:2] in ("=", "+", "-", "@", "\t", "\r") \
        else text


def _rows(r: SubmissionResult) -> list[list[str]]:
    return [[csv_safe(v) for v in (r.student, r.file, r.chapter or "", e.id, e.title,
                                   e.verdict, e.message, r.status, r.detail, e.flag)]
            for e in r.exercises.values()]


def check_writable(out: Path, feedback: Path) -> None:
    """Fail before the first kernel starts if the gradebook or the feedback folder cannot be
    written (raises :class:`~acmpc_lib.errors.ACMPCError`)."""
    if out.is_dir() or not out.name or out.name in (".", ".."):
        raise ACMPCError(f"--out {out} is a folder, not a file.",
                         hint="give a file name, e.g. --out grades/gradebook.csv.")
    if feedback.exists() and not feedback.is_dir():
        raise ACMPCError(f"--feedback {feedback} is a file, not a folder.")
    for folder, what in ((out.parent, "--out"), (feedback, "--feedback")):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=folder, prefix=".acmpc-write-test-"):
                pass
        except OSError as exc:
            raise ACMPCError(f"{what}: cannot write into {folder}: {exc.strerror or exc}.",
                             hint="choose a writable place for the gradebook.") from None
    if out.exists():
        try:
            with out.open("a", encoding="utf-8"):
                pass
        except OSError as exc:
            raise ACMPCError(f"--out {out} cannot be written: {exc.strerror or exc}.") from None


def read_gradebook(path: Path) -> list[SubmissionResult]:
    """The submissions of an existing gradebook (for ``--resume``)."""
    results: dict[str, SubmissionResult] = {}
    with path.open(newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            row = {k: _unsafe(v or "") for k, v in row.items() if k is not None}
            r = results.get(row["file"])
            if r is None:
                r = results[row["file"]] = SubmissionResult(
                    row["file"], row["student"], row["chapter"] or None, row["status"],
                    row.get("detail", ""))
            r.exercises[row["exercise"]] = ExerciseResult(row["exercise"], row["title"],
                                                          row["verdict"], row["message"],
                                                          row.get("flag", ""))
    return list(results.values())


def write_gradebook(results: list[SubmissionResult], path: Path) -> None:
    """CSV, one row per student and exercise (written whole, then moved into place)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for r in results:
            w.writerows(_rows(r))
    os.replace(tmp, path)


class Gradebook:
    """The gradebook CSV while grading: each submission's rows are appended (and flushed) as
    it finishes, so a crash keeps what was graded; :meth:`finish` rewrites it in the
    submissions' order."""

    def __init__(self, path: Path, *, resume: bool) -> None:
        self.path = path
        self.done = read_gradebook(path) if resume and path.is_file() else []
        write_gradebook(self.done, path)
        self._fh = path.open("a", newline="", encoding="utf-8")
        self._w = csv.writer(self._fh)

    def add(self, r: SubmissionResult) -> None:
        self._w.writerows(_rows(r))
        self._fh.flush()

    def finish(self, results: list[SubmissionResult]) -> None:
        self._fh.close()
        write_gradebook(results, self.path)


_ICON = {SOLVED: "✅", NOT_YET: "⏳", ERROR: "❌", MISSING: "❓", UNVERIFIED: "❔"}


def feedback_name(student: str) -> str:
    """The feedback file stem of ``student``: the name itself when it is a plain lower-case
    file name, else a file-name version of it plus 8 hex digits of its hash (``bob smith``
    and ``bob_smith`` get different files, so do ``Bob`` and ``bob``)."""
    import hashlib

    slug = re.sub(r"[^\w.-]+", "_", student).lstrip(".")[:80] or "student"
    if slug == student and slug == slug.lower() and not re.search(r"-[0-9a-f]{8}$", slug):
        return slug
    return f"{slug}-{hashlib.sha256(student.encode('utf-8')).hexdigest()[:8]}"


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
        safe = feedback_name(student)
        (folder / f"{safe}.md").write_text("\n".join(md), encoding="utf-8")
        (folder / f"{safe}.html").write_text(
            "<!doctype html><html><head><meta charset='utf-8'><title>Feedback "
            f"{html.escape(student)}</title></head><body>" + "\n".join(body) + "</body></html>",
            encoding="utf-8")
        written[student] = folder / f"{safe}.md"
    return written


def _crashed(path: Path, exc: BaseException) -> SubmissionResult:
    msg = f"the grader failed on this file: {type(exc).__name__}: {exc}".splitlines()[0][:300]
    return SubmissionResult(str(path), path.stem, None, "grader error", msg,
                            {"*": ExerciseResult("*", "whole submission", ERROR, msg)})


#: seconds ``acmpc grade --scheduler`` waits for the scheduler to answer
CONNECT_TIMEOUT_S = 10.0


def _grade_on_dask(todo: list[Path], chapters: list[Chapter], course_root: Path, kw: dict,
                   record, scheduler: str, connect_timeout_s: float) -> None:
    """Each submission a task on the Dask cluster at ``scheduler``; the whole class gets
    (timeout + 2 min + the re-check deadlines of its exercises) per submission, as if graded
    one after the other."""
    from acmpc_lib.course.execute import SHUTDOWN_TIMEOUT, STARTUP_TIMEOUT

    try:
        from distributed import Client, as_completed
    except ImportError:  # pragma: no cover - environment.txt installs it
        raise ACMPCError("--scheduler needs dask.distributed (pip install 'dask[distributed]')."
                         ) from None
    try:
        client = Client(scheduler, timeout=f"{float(connect_timeout_s)}s",
                        set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ACMPCError(f"cannot reach the Dask scheduler at {scheduler}: {exc}",
                         hint="start one with `dask scheduler` and `dask worker ADDRESS`."
                         ) from None
    most = max((len(c.exercises) for c in chapters), default=0)
    budget = len(todo) * (kw["timeout"] + STARTUP_TIMEOUT + SHUTDOWN_TIMEOUT + 120
                          + RECHECK_TIMEOUT_S * most)
    try:
        # slot: the submission's place in the list (a worker with several threads then runs
        # its concurrent kernels as different users, up to UID_SLOTS at once)
        futures = {client.submit(grade_file, f, chapters, course_root, pure=False, slot=i,
                                 **kw): f for i, f in enumerate(todo)}
        try:
            for fut in as_completed(list(futures), timeout=budget, loop=client.loop):
                f = futures.pop(fut)
                try:
                    r = fut.result()
                except Exception as exc:  # noqa: BLE001 - a lost task fails one file
                    r = _crashed(f, exc)
                record(f, r)
        except TimeoutError:
            for fut, f in futures.items():
                fut.cancel()
                record(f, _crashed(f, TimeoutError(f"no result from the cluster within "
                                                   f"{budget:g} s")))
    finally:
        client.close()


def grade_all(files: list[Path], chapters: list[Chapter], course_root: Path, *,
              timeout: float, out: Path, feedback: Path, jobs: int = 1,
              limits: Limits | None = None, sandbox: bool | None = None,
              resume: bool = False, progress=None, scheduler: str | None = None,
              connect_timeout_s: float | None = None) -> list[SubmissionResult]:
    """Grade ``files`` ``jobs`` at a time (worker threads, each driving its submission's
    kernel and re-check processes; 1: one after the other; ``scheduler``: on
    the workers of that Dask scheduler, which must see the same paths), appending each
    submission's rows to ``out`` as it finishes and rewriting its student's feedback files;
    with ``resume`` the files already in ``out`` are not graded again. ``progress(result)``
    is called for each graded submission. ``connect_timeout_s``: the deadline for reaching
    the scheduler [s] (default :data:`CONNECT_TIMEOUT_S`). Returns the results in the order
    of ``files``."""
    check_writable(out, feedback)
    book = Gradebook(out, resume=resume)
    done = {Path(r.file).resolve(): r for r in book.done}
    todo = [f for f in files if f.resolve() not in done]
    got: dict[Path, SubmissionResult] = {}

    def record(f: Path, r: SubmissionResult) -> None:
        got[f.resolve()] = r
        book.add(r)
        mine = [x for x in [*done.values(), *got.values()] if x.student == r.student]
        write_feedback(mine, feedback)
        if progress is not None:
            progress(r)

    kw = {"timeout": timeout, "limits": limits, "sandbox": sandbox}
    try:
        if scheduler is not None:
            _grade_on_dask(todo, chapters, course_root, kw, record, scheduler,
                           CONNECT_TIMEOUT_S if connect_timeout_s is None else connect_timeout_s)
        elif jobs <= 1:
            for f in todo:
                try:
                    r = grade_file(f, chapters, course_root, **kw)
                except Exception as exc:  # noqa: BLE001 - one file never stops the class
                    r = _crashed(f, exc)
                record(f, r)
        else:
            # threads, not processes: a submission's work runs in its kernel and re-check
            # child (both processes of their own), and what the grader does meanwhile is
            # waiting on them; a spawned worker process re-imported the library (about 1 s
            # each, measured: 3 submissions took 5.4 s on 2 workers, 3.0 s on 1)
            import queue
            from concurrent.futures import ThreadPoolExecutor, as_completed

            slots: queue.Queue[int] = queue.Queue()
            for i in range(jobs):
                slots.put(i)

            def in_a_slot(f: Path) -> SubmissionResult:
                slot = slots.get()  # at most ``jobs`` run, each with a slot of its own
                try:
                    return grade_file(f, chapters, course_root, slot=slot, **kw)
                finally:
                    slots.put(slot)

            with ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="grade") as pool:
                futures = {pool.submit(in_a_slot, f): f for f in todo}
                for fut in as_completed(futures):
                    f = futures[fut]
                    try:
                        r = fut.result()
                    except Exception as exc:  # noqa: BLE001 - a dead worker fails one file
                        r = _crashed(f, exc)
                    record(f, r)
    finally:
        ordered = [r for f in files for r in [got.get(f.resolve()) or done.get(f.resolve())]
                   if r is not None]
        known = {Path(r.file).resolve() for r in ordered}
        ordered += [r for k, r in done.items() if k not in known]
        book.finish(ordered)
    write_feedback(ordered, feedback)
    return ordered


def summary(results: list[SubmissionResult]) -> dict:
    """Counts over all submissions."""
    verdicts = Counter(e.verdict for r in results for e in r.exercises.values())
    return {"submissions": len(results),
            "students": len({r.student for r in results}),
            "status": dict(Counter(r.status for r in results)),
            "verdicts": dict(verdicts),
            "solved": sum(r.score for r in results),
            "exercises": sum(r.max_score for r in results),
            "flagged": sorted({r.file for r in results
                               if any(e.flag for e in r.exercises.values())})}
