"""``acmpc book --out DIR``: build the course website (static, works without network).

Executes every chapter (without solution cells), renders math to MathML at build time and
writes ``DIR/index.html`` (chapter map, learning objectives, exercises, thesis citation), one
page per chapter, ``DIR/figures.html`` and ``DIR/figures/`` (named PNGs, ``index.md``).
Open ``DIR/index.html`` in a browser, or serve it: ``python -m http.server -d DIR``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from acmpc_lib.cli.validation import finite_float, nonempty
from acmpc_lib.errors import ACMPCError

NAME = "book"
HELP = "build the course website from the executed chapters (offline, math as MathML)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=nonempty, default="build/site",
                        help="site folder (default: %(default)s)")
    parser.add_argument("--only", nargs="+", type=nonempty, default=None,
                        help="chapter numbers or name fragments, e.g. --only 01 07")
    parser.add_argument("--timeout", type=finite_float(0.0, 3600.0, lo_open=True, what="--timeout",
                                                       reason="a chapter runs in well under a "
                                                       "minute"), default=600,
                        help="seconds one chapter may run (default: %(default)s)")
    parser.add_argument("--course", type=nonempty, default=None,
                        help="course folder with notebooks/ (default: this repository)")


def validate(args: argparse.Namespace) -> None:
    """The course and the chapters of --only exist, before any chapter runs."""
    from acmpc_lib.course.chapters import chapter_paths, find_root

    chapter_paths(find_root(args.course), args.only)


def run(args: argparse.Namespace) -> dict:
    from acmpc_lib.course.book import build_site
    from acmpc_lib.course.chapters import find_root

    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise ACMPCError(f"--timeout must be a positive number of seconds, got {args.timeout}.")
    try:
        site = build_site(find_root(args.course), Path(args.out), only=args.only,
                          timeout=args.timeout)
    except OSError as exc:
        raise ACMPCError(f"cannot write the site: {exc}") from None
    return {"out_dir": str(site.out.resolve()), "index": str((site.out / "index.html").resolve()),
            "seconds": round(site.seconds, 2),
            "chapters": [{"chapter": p.stem, "seconds": round(p.seconds, 2),
                          "figures": len(p.figures), "exercises": [i for i, _ in p.exercises]}
                         for p in site.chapters],
            "math": {"rendered": site.math.rendered, "failed": len(site.math.failed)}}


def format_text(result: dict) -> None:
    for c in result["chapters"]:
        print(f"{c['chapter']:<32} {c['seconds']:7.1f} s  {c['figures']:3d} figures")
    print(f"math: {result['math']['rendered']} formulas as MathML, {result['math']['failed']} "
          "failed")
    print(f"site built in {result['seconds']} s: open {result['index']}")
