"""``acmpc handout --out DIR``: write the student hand-out (chapters without outputs or
solutions, the library, data/, environment.txt, a student README)."""

from __future__ import annotations

import argparse

from acmpc_lib.cli.validation import nonempty

NAME = "handout"
HELP = "write the student hand-out: chapters without solutions, library, data, README"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=nonempty, required=True,
                        help="folder to write, outside the course (must be empty or new)")
    parser.add_argument("--force", action="store_true",
                        help="replace an earlier hand-out (a folder carrying its marker "
                             "file .acmpc_handout.json); any other folder is refused")
    parser.add_argument("--course", type=nonempty, default=None,
                        help="course folder with notebooks/ (default: this repository)")


def validate(args: argparse.Namespace) -> None:
    """The course has chapters and --out is a folder the hand-out may write (outside the
    course; empty, new, or with --force an earlier hand-out), before anything is written."""
    from pathlib import Path

    from acmpc_lib.course.chapters import chapter_paths, find_root
    from acmpc_lib.course.handout import check_handout_target
    from acmpc_lib.errors import ProblemDefinitionError

    root = find_root(args.course)
    out = Path(args.out)
    check_handout_target(root, out, force=args.force)
    chapter_paths(root)
    parent = next((p for p in [out, *out.parents] if p.exists()), Path("."))
    if not parent.is_dir():
        raise ProblemDefinitionError(f"--out {args.out}: cannot write there ({parent} is not "
                                     "a folder).", term="--out",
                                     hint="choose a writable folder.")


def run(args: argparse.Namespace) -> dict:
    from pathlib import Path

    from acmpc_lib.course.chapters import find_root
    from acmpc_lib.course.handout import build_handout
    from acmpc_lib.errors import ACMPCError

    try:
        h = build_handout(find_root(args.course), Path(args.out), force=args.force)
    except OSError as exc:
        raise ACMPCError(f"cannot write the hand-out: {exc}") from None
    return {"out_dir": str(h.out.resolve()), "notebooks": h.notebooks, "files": h.files}


def format_text(result: dict) -> None:
    print(f"hand-out with {len(result['notebooks'])} chapters ({result['files']} files) "
          f"written to {result['out_dir']}")
    print("students run: pip install -r environment.txt && jupyter lab notebooks/")
