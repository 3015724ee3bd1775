"""``acmpc grade``: execute students' notebooks and write a gradebook and feedback files.

Every submission runs in a fresh kernel in its own sandbox (bubblewrap, where installed: no
network, no view of the course, the other submissions, the gradebook or the grader; resource
limits everywhere) with a hard per-notebook deadline. The grader computes every verdict
itself, in its own process, from the answers the kernel hands over as plain JSON (solved /
not yet / error / check cell missing / unverified); a notebook whose own verdict outputs
disagree is flagged. Each submission's rows are appended to the gradebook CSV as it finishes
(``--resume`` skips those already there); one feedback file per student (markdown and HTML).
A submission that crashes, hangs, hits a limit, is not a notebook or lost its check cells gets
rows saying so; the grader always finishes every submission.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from acmpc_lib.cli.validation import cpu_cap, finite_float, nonempty, positive_int
from acmpc_lib.errors import ACMPCError

NAME = "grade"
HELP = "execute submitted notebooks, write a gradebook CSV and one feedback file per student"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from acmpc_lib.course.sandbox import Limits

    d = Limits()
    parser.add_argument("submissions", nargs="+",
                        help="submitted notebooks (a folder stands for every .ipynb in it)")
    parser.add_argument("--out", type=nonempty, default="gradebook.csv",
                        help="gradebook CSV (default: %(default)s)")
    parser.add_argument("--feedback", type=nonempty, default=None,
                        help="folder for the feedback files (default: <out stem>_feedback/)")
    parser.add_argument("--timeout", type=finite_float(0.0, 3600.0, lo_open=True, what="--timeout",
                                                       reason="a chapter runs in well under a "
                                                       "minute"), default=300.0,
                        help="seconds one notebook may run, a hard wall-clock limit (default: "
                             "%(default)s)")
    parser.add_argument("--course", type=nonempty, default=None,
                        help="hand-out or repository whose chapters define the exercises "
                             "(default: this repository)")
    parser.add_argument("--jobs", type=positive_int(cpu_cap(), reason="the number of CPUs of "
                                                    "this machine", what="--jobs"),
                        default=cpu_cap(),
                        help="submissions graded at once (default: one per CPU, %(default)s)")
    parser.add_argument("--scheduler", type=_scheduler_address, default=None,
                        metavar="ADDRESS",
                        help="grade on a Dask cluster (e.g. tcp://host:8786) instead of --jobs "
                             "local ones; the workers must see the same paths")
    parser.add_argument("--resume", action="store_true",
                        help="keep the submissions already in --out and grade only the others")
    parser.add_argument("--sandbox", choices=("auto", "require", "off"), default="auto",
                        help="bubblewrap sandbox per submission: auto (where bwrap works; "
                             "says so once where not), require (exit 2 where it does not), "
                             "off (resource limits only)")
    parser.add_argument("--memory-limit", type=positive_int(1 << 20, what="--memory-limit",
                                                            reason="1 TiB"),
                        default=d.memory_mb,
                        help="MiB of address space per kernel (default: %(default)s: a chapter "
                             "kernel maps about 1.5 GiB)")
    parser.add_argument("--cpu-limit", type=positive_int(36000, what="--cpu-limit",
                                                         reason="ten hours"), default=None,
                        help="CPU seconds per kernel (default: twice --timeout plus 30: BLAS "
                             "threads may burn more than a core, the deadline stops the rest)")
    parser.add_argument("--file-limit", type=positive_int(1 << 20, what="--file-limit",
                                                          reason="1 TiB"),
                        default=d.file_mb,
                        help="MiB of the largest file a kernel may write (default: "
                             "%(default)s: no chapter writes more than a figure)")
    parser.add_argument("--process-limit", type=positive_int(100_000, what="--process-limit",
                                                             reason="a system's pid range"),
                        default=d.processes,
                        help="processes and threads per kernel (default: %(default)s: a kernel "
                             "runs about 20 threads; enforced for a root grader in bwrap)")


def _scheduler_address(text: str) -> str:
    from acmpc_lib.cli.scenario import scheduler_address

    return scheduler_address(text)


def run(args: argparse.Namespace) -> dict:
    from acmpc_lib.course.chapters import find_root, load_chapters
    from acmpc_lib.course.grade import check_writable, expand, grade_all, summary
    from acmpc_lib.course.sandbox import Limits, bwrap_problem, platform_limits_note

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
    if out.is_dir() or out.name in ("", ".", ".."):
        raise ACMPCError(f"--out {args.out} is a folder, not a file.",
                         hint="give a file name, e.g. --out grades/gradebook.csv.")
    feedback = Path(args.feedback) if args.feedback else out.with_name(out.stem + "_feedback")
    check_writable(out, feedback)
    if args.sandbox == "require" and bwrap_problem() is not None:
        raise ACMPCError(f"--sandbox require: {bwrap_problem()}.")
    use_bwrap = {"auto": bwrap_problem() is None, "require": True, "off": False}[args.sandbox]
    note = platform_limits_note(use_bwrap)
    print(f"grade: {note}", file=sys.stderr)
    limits = Limits(args.memory_limit, args.cpu_limit, args.file_limit, args.process_limit)

    def progress(r) -> None:
        if not args.json:
            print(f"{r.student:<20} {Path(r.file).name:<40} {r.status:<15} "
                  f"{r.score}/{r.max_score} solved ({r.seconds:.1f} s)", file=sys.stderr)

    try:
        results = grade_all(files, chapters, root, timeout=args.timeout, out=out,
                            feedback=feedback, jobs=min(args.jobs, len(files)), limits=limits,
                            sandbox=use_bwrap, resume=args.resume, progress=progress,
                            scheduler=args.scheduler)
    except OSError as exc:
        raise ACMPCError(f"cannot write the gradebook: {exc}") from None
    summ = summary(results) | {"gradebook": str(out), "feedback_dir": str(feedback),
                               "sandbox": note}
    return {"submissions": [r.as_json() for r in results], "summary": summ}


def format_text(result: dict) -> None:
    s = result["summary"]
    print(f"{s['submissions']} submissions of {s['students']} students: {s['solved']}/"
          f"{s['exercises']} exercises solved; status {s['status']}")
    if s.get("flagged"):
        print(f"flagged (verdict outputs that disagree with the grader): {len(s['flagged'])} "
              f"file(s): {', '.join(s['flagged'])}")
    print(f"gradebook: {s['gradebook']}   feedback: {s['feedback_dir']}/")
