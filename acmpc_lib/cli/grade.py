"""``acmpc grade``: execute students' notebooks and write a gradebook and feedback files.

Every submission runs in a fresh kernel in its own temporary folder with a per-notebook
timeout; every exercise check's verdict (solved / not yet / error / check cell missing) and
message goes into the gradebook CSV (one row per student and exercise) and into one feedback
file per student (markdown and HTML). A submission that crashes, hangs, is not a notebook or
lost its check cells gets rows saying so; the grader always finishes every submission.
Students' code runs with your rights: grade in a throw-away account or container.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from acmpc_lib.cli.validation import finite_float, nonempty
from acmpc_lib.errors import ACMPCError

NAME = "grade"
HELP = "execute submitted notebooks, write a gradebook CSV and one feedback file per student"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("submissions", nargs="+",
                        help="submitted notebooks (a folder stands for every .ipynb in it)")
    parser.add_argument("--out", type=nonempty, default="gradebook.csv",
                        help="gradebook CSV (default: %(default)s)")
    parser.add_argument("--feedback", type=nonempty, default=None,
                        help="folder for the feedback files (default: <out stem>_feedback/)")
    parser.add_argument("--timeout", type=finite_float(0.0, 3600.0, lo_open=True, what="--timeout",
                                                       reason="a chapter runs in well under a "
                                                       "minute"), default=300.0,
                        help="seconds one notebook may run (default: %(default)s)")
    parser.add_argument("--course", type=nonempty, default=None,
                        help="hand-out or repository whose chapters define the exercises "
                             "(default: this repository)")


def run(args: argparse.Namespace) -> dict:
    from acmpc_lib.course.chapters import find_root, load_chapters
    from acmpc_lib.course.grade import expand, grade_file, summary, write_feedback, write_gradebook

    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise ACMPCError(f"--timeout must be a positive number of seconds, got {args.timeout}.")
    root = find_root(args.course)
    chapters = load_chapters(root)
    missing = [s for s in args.submissions if not Path(s).exists()]
    if missing:
        raise ACMPCError(f"no such submission: {', '.join(missing)}.")
    files = expand(args.submissions)
    if not files:
        raise ACMPCError("no submissions found.", hint="pass notebooks or folders with .ipynb.")
    out = Path(args.out)
    feedback = Path(args.feedback) if args.feedback else out.with_name(out.stem + "_feedback")
    results = []
    for f in files:
        r = grade_file(f, chapters, root, timeout=args.timeout)
        if not args.json:
            print(f"{r.student:<20} {Path(r.file).name:<40} {r.status:<15} "
                  f"{r.score}/{r.max_score} solved ({r.seconds:.1f} s)", file=sys.stderr)
        results.append(r)
    try:
        write_gradebook(results, out)
        write_feedback(results, feedback)
    except OSError as exc:
        raise ACMPCError(f"cannot write the gradebook: {exc}") from None
    summ = summary(results) | {"gradebook": str(out), "feedback_dir": str(feedback)}
    return {"submissions": [r.as_json() for r in results], "summary": summ}


def format_text(result: dict) -> None:
    s = result["summary"]
    print(f"{s['submissions']} submissions of {s['students']} students: {s['solved']}/"
          f"{s['exercises']} exercises solved; status {s['status']}")
    print(f"gradebook: {s['gradebook']}   feedback: {s['feedback_dir']}/")
