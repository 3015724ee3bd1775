"""Chapter 11's full comparison: ACMPC (Clarabel, cvxpy, exact cost-to-go) against NMPC.

    python benchmarks/bench_nmpc_compare.py                       # 8 seeds, H = 1 2 5 10 50
    python benchmarks/bench_nmpc_compare.py --seeds 2 --H 2 10 --out /tmp/cmp.json

Scenarios 2 and 3 (thesis 5.2.4) on the corrected closed loop, one process (step times free
of competing workers), the load average recorded before and after. Writes the rows of
:func:`acmpc_lib.studies.nmpc_compare.compare_controllers` as JSON and prints the table.
"""

from __future__ import annotations

import argparse
import json
import os
import time
import warnings
from pathlib import Path

from acmpc_lib.studies.nmpc_compare import compare_controllers


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--H", type=int, nargs="+", default=[1, 2, 5, 10, 50])
    ap.add_argument("--scenarios", type=int, nargs="+", default=[2, 3])
    ap.add_argument("--out", type=Path,
                    default=Path(__file__).resolve().parents[1] / "data" / "benchmarks"
                    / "nmpc_compare_full.json")
    args = ap.parse_args()
    load_before = os.getloadavg()
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the seam's and the fallbacks' warnings are counted
        cmp = compare_controllers(tuple(args.scenarios), tuple(args.H), args.seeds)
    out = {"command": "python benchmarks/bench_nmpc_compare.py "
                      f"--seeds {args.seeds} --H {' '.join(map(str, args.H))}",
           "wall_s": time.perf_counter() - start, "load_average_before": load_before,
           "load_average_after": os.getloadavg(), "cpus": os.cpu_count(),
           "rows": [r.as_dict() for r in cmp.rows]}
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(cmp.markdown())
    print(f"{out['wall_s']:.0f} s, load average {load_before[0]:.1f} -> "
          f"{out['load_average_after'][0]:.1f}; wrote {args.out}")


if __name__ == "__main__":
    main()
