"""``acmpc figures``: execute every chapter notebook headless and write all its figures.

The headless alternative to ``jupyter lab notebooks/``: each notebook runs top to bottom in
a fresh kernel (inline matplotlib backend) and every PNG it displays is written to
``OUT/<notebook>/fig_<cell>_<k>.png``. A failing cell is reported with its notebook and
cell number and the command exits non-zero.
"""

from __future__ import annotations

import argparse
import base64
import os
import time
from pathlib import Path

from acmpc_lib.cli.validation import check_existing_dir, check_writable_dir, nonempty, positive_int
from acmpc_lib.errors import ACMPCError

NAME = "figures"
HELP = "run every chapter notebook headless and write its figures to a folder"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="figures",
                        help="output folder (default: figures/); checked writable first")
    parser.add_argument("--notebooks", default=None,
                        help="folder with the chapter notebooks (default: ./notebooks)")
    parser.add_argument("--only", nargs="+", type=nonempty, default=None,
                        help="chapter numbers or name fragments to run, e.g. --only 01 04")
    parser.add_argument("--timeout", type=positive_int(3600, reason="no chapter cell needs "
                                                       "more than a minute"),
                        default=600, help="per-cell timeout [s], 1..3600")


def _notebook_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    here = Path.cwd() / "notebooks"
    if here.is_dir():
        return here
    return Path(__file__).resolve().parents[2] / "notebooks"


def _paths(args: argparse.Namespace) -> list[Path]:
    if args.notebooks is not None:
        check_existing_dir(args.notebooks, "--notebooks")
    nb_dir = _notebook_dir(args.notebooks)
    paths = sorted(nb_dir.glob("[0-9][0-9]_*.ipynb"))
    if args.only:
        paths = [p for p in paths if any(o in p.name for o in args.only)]
    if not paths:
        raise ACMPCError(f"no chapter notebooks found in {nb_dir}"
                         f"{' matching ' + str(args.only) if args.only else ''}.",
                         hint="run from the repository root or pass --notebooks DIR.")
    return paths


def validate(args: argparse.Namespace) -> None:
    """Notebooks exist and the output folder is writable, before any notebook runs."""
    _paths(args)
    check_writable_dir(args.out, "--out")


def run(args: argparse.Namespace) -> dict:
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError

    paths = _paths(args)
    out = check_writable_dir(args.out, "--out")
    # the inline backend renders PNGs in a headless kernel (Agg would show nothing)
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"
    report = []
    for path in paths:
        nb = nbformat.read(path, as_version=4)
        start = time.perf_counter()
        client = NotebookClient(nb, timeout=args.timeout, kernel_name="python3",
                                resources={"metadata": {"path": str(path.parent)}})
        try:
            client.execute()
        except CellExecutionError as exc:
            first = str(exc).strip().splitlines()[-1] if str(exc).strip() else "error"
            raise ACMPCError(f"{path.name} failed: {first}") from None
        seconds = time.perf_counter() - start
        target = out / path.stem
        target.mkdir(parents=True, exist_ok=True)
        count = 0
        for ci, cell in enumerate(nb.cells):
            for k, output in enumerate(cell.get("outputs", [])):
                png = output.get("data", {}).get("image/png")
                if png:
                    (target / f"fig_{ci:02d}_{k}.png").write_bytes(base64.b64decode(png))
                    count += 1
        report.append({"notebook": path.name, "seconds": round(seconds, 2), "figures": count})
    return {"out_dir": str(out.resolve()), "notebooks": report,
            "total_seconds": round(sum(r["seconds"] for r in report), 2)}


def format_text(result: dict) -> None:
    for r in result["notebooks"]:
        print(f"{r['notebook']:<40} {r['seconds']:7.1f} s  {r['figures']:3d} figures")
    print(f"figures written to {result['out_dir']} (total {result['total_seconds']} s)")
