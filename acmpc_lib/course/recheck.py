"""The grader's re-check of one submission's answers, run as a child process of ``acmpc
grade`` (``python -m acmpc_lib.course.recheck``) so that a deadline can stop it.

Decoding an answer rebuilds library objects and re-solves plans or re-runs closed loops
(:mod:`acmpc_lib.exercises.objects`), and a course's own ``checks/*.py`` may do anything: in
the grader's process nothing could stop a re-check that runs too long.
:func:`acmpc_lib.course.grade.grade_file` starts this child when the notebook starts (its
imports overlap the notebook's run), waits for each verdict with a deadline and kills the
child past it.

The protocol is plain JSON, one object a line (no pickles). On stdin: first
``{"chapter": stem, "course_root": folder}`` (the child imports the chapter's check modules
and answers ``{"ready": true}``), then ``{"seed": int | null, "jobs": [{"check": name,
"answer": {...}}, ...]}``; for each job, in order, the child writes ``{"verdict": ...,
"message": ...}``. Anything the checks print goes to stderr, never into the protocol.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path


def _verdicts(lines, write, chapter, course_root: Path) -> None:
    """Answer each job of the second line of ``lines`` with ``write(dict)``."""
    from acmpc_lib.course.grade import ERROR, _grader_verdict, check_function

    request = json.loads(next(lines))
    seed = request.get("seed")
    for job in request.get("jobs", []):
        fn = check_function(chapter, str(job.get("check")), course_root)
        if fn is None:
            verdict, message = ERROR, f"the course defines no {job.get('check')}"
        else:
            verdict, message = _grader_verdict(fn, job.get("answer") or {}, seed)
        write({"verdict": verdict, "message": message})


def main() -> int:
    """The child's whole life: read the chapter, import its checks, say ready, answer the
    jobs, exit 0 (1 on a malformed request, with the reason on stderr)."""
    out = os.fdopen(os.dup(1), "w", encoding="utf-8")
    os.dup2(2, 1)  # a check's print() goes to stderr, not into the protocol
    sys.stdout = sys.stderr

    def write(obj: dict) -> None:
        out.write(json.dumps(obj) + "\n")
        out.flush()

    from acmpc_lib.course.chapters import Chapter
    from acmpc_lib.course.grade import check_function

    lines = iter(sys.stdin.readline, "")
    try:
        head = json.loads(next(lines))
        course_root = Path(head["course_root"])
        chapter = Chapter(str(head["chapter"]), course_root / "notebooks", ())
        check_function(chapter, "", course_root)  # imports the chapter's check modules
        write({"ready": True})
        _verdicts(lines, write, chapter, course_root)
    except (StopIteration, KeyError, TypeError, ValueError) as exc:
        print(f"acmpc recheck: malformed request: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
