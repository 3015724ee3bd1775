"""``acmpc figures``: execute every chapter notebook headless and write all its figures.

The headless alternative to ``jupyter lab notebooks/``: each notebook runs top to bottom in
a fresh kernel (inline matplotlib backend) and every PNG it displays is written to ``OUT/``,
named after its chapter and its title (``07_scenario_3_joint_angles.png``; a figure without
a title is ``NN_cellCC_K.png``). ``OUT/index.md`` lists every figure with its caption, ready
for slides. The notebooks are found and ``OUT`` is checked writable before any notebook runs;
a failing cell is reported with its notebook and cell number and the command exits non-zero.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from acmpc_lib.cli.validation import check_existing_dir, check_writable_dir, nonempty, positive_int
from acmpc_lib.errors import ACMPCError

NAME = "figures"
HELP = "run every chapter notebook headless and write its named figures and an index"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="figures",
                        help="output folder (default: figures/); checked writable first")
    parser.add_argument("--notebooks", default=None,
                        help="folder with the chapter notebooks (default: ./notebooks)")
    parser.add_argument("--only", nargs="+", type=nonempty, default=None,
                        help="chapter numbers or name fragments to run, e.g. --only 01 04")
    parser.add_argument("--timeout", type=positive_int(3600, reason="no chapter needs more "
                                                       "than a few minutes"),
                        default=600, help="seconds one notebook may run, 1..3600 (default 600)")


def _paths(args: argparse.Namespace) -> list[Path]:
    from acmpc_lib.course.chapters import chapter_paths, find_root, notebook_paths

    if args.notebooks is not None:
        return notebook_paths(check_existing_dir(args.notebooks, "--notebooks"), args.only)
    return chapter_paths(find_root(), args.only)


def validate(args: argparse.Namespace) -> None:
    """Notebooks exist and the output folder is writable, before any notebook runs."""
    _paths(args)
    check_writable_dir(args.out, "--out")


def run(args: argparse.Namespace) -> dict:
    from acmpc_lib.course.figures import collect_figures, run_chapter, write_figures

    paths = _paths(args)
    out = check_writable_dir(args.out, "--out")
    report, figs = [], []
    for path in paths:
        run = run_chapter(path, timeout=args.timeout)
        if run.status != "ok":
            raise ACMPCError(f"{path.name} failed: {run.detail}")
        found = collect_figures(path.stem, run.nb)
        figs += found
        report.append({"notebook": path.name, "seconds": round(run.seconds, 2),
                       "figures": len(found), "files": [f.name for f in found]})
    try:
        index = write_figures(figs, out)
    except OSError as exc:
        raise ACMPCError(f"cannot write the figures: {exc}") from None
    return {"out_dir": str(out.resolve()), "index": str(index.resolve()), "notebooks": report,
            "total_seconds": round(sum(r["seconds"] for r in report), 2)}


def format_text(result: dict) -> None:
    for r in result["notebooks"]:
        print(f"{r['notebook']:<40} {r['seconds']:7.1f} s  {r['figures']:3d} figures")
    print(f"figures written to {result['out_dir']} (index: {result['index']}, "
          f"total {result['total_seconds']} s)")
