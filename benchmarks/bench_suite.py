"""Benchmark 4: wall time of every notebook under ``pytest --nbval-lax``, as CI runs them.

    MPLBACKEND=Agg python benchmarks/bench_suite.py            # all notebooks, table
    MPLBACKEND=Agg python benchmarks/bench_suite.py --json     # one JSON object
    python benchmarks/bench_suite.py notebooks/10_solvers_and_speed.ipynb

One pytest process runs the notebooks one after the other (as ``pytest`` in CI does);
the per-notebook figure is the sum of its cells' times from pytest's JUnit report (the first
cell includes the kernel start). See ``acmpc_lib.bench.suite``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
from pathlib import Path

from acmpc_lib.bench.suite import time_notebooks
from acmpc_lib.cli import to_jsonable

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("notebooks", nargs="*", help="notebooks (default: all)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("MPLBACKEND", "Agg")
    result = time_notebooks(ROOT, [Path(p) for p in args.notebooks] or None)
    out = result.as_dict()
    out["machine"] = {"python": platform.python_version(), "cpus": os.cpu_count()}
    if args.json:
        print(json.dumps(to_jsonable(out)))
        return
    print(f"{'notebook':60s} {'cells':>5s} {'time [s]':>9s}  status")
    for nb in result.notebooks:
        status = "ok" if nb.failures == 0 else f"{nb.failures} FAILED"
        print(f"{nb.path:60s} {nb.cells:5d} {nb.seconds:9.1f}  {status}")
    print(f"{'sum of cells':60s} {'':5s} {result.total_cells_s:9.1f}")
    print(f"{'pytest wall time (start-up, collection included)':60s} {'':5s} "
          f"{result.wall_s:9.1f}  exit code {result.returncode}")


if __name__ == "__main__":
    main()
