"""Benchmark 1: the offline solve of task (5.5), our SQP and AL next to CasADi+IPOPT and rai KOMO.

    python benchmarks/bench_ocp.py                 # table
    python benchmarks/bench_ocp.py --json          # one JSON object
    python benchmarks/bench_ocp.py --xi 0.025 --repeats 11 --guess elbow_down

Peers come from ``pip install -r benchmarks/requirements.txt`` (rai also needs the Debian
package ``liblapack3``); a missing one is skipped with a note. See ``acmpc_lib.bench.ocp``
for what is timed and how the same problem is posed for every solver.
"""

from __future__ import annotations

import argparse
import json
import platform

from acmpc_lib.bench.ocp import COST_TOLERANCE_REL, TIME_RATIO_TARGET, compare_ocp
from acmpc_lib.cli import to_jsonable


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--xi", type=float, default=0.025)
    parser.add_argument("--repeats", type=int, default=11)
    parser.add_argument("--guess", default="straight_line")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    cmp = compare_ocp(args.xi, guess=args.guess, repeats=args.repeats)
    out = cmp.as_dict()
    out["machine"] = {"python": platform.python_version(), "cpu": platform.processor(),
                      "repeats": args.repeats}
    if args.json:
        print(json.dumps(to_jsonable(out)))
        return
    fast = cmp.fastest_peer
    print(f"task (5.5), xi = {args.xi}, initial guess '{args.guess}', "
          f"median of {args.repeats} solves")
    print(f"{'solver':8s} {'cost':>20s} {'violation':>10s} {'time [ms]':>10s} "
          f"{'/ fastest peer':>15s} {'iters':>6s}  status")
    for name, r in cmp.results.items():
        if not r.available:
            print(f"{name:8s} {r.note}")
            continue
        rel = (r.time_s / fast.time_s) if fast and r.time_s else float("nan")
        print(f"{name:8s} {r.cost:20.14f} {r.violation:10.1e} {1e3 * r.time_s:10.1f} "
              f"{rel:15.2f} {r.iterations!s:>6s}  {r.status}")
    if out["cost_gap_rel"] is not None:
        print(f"our best cost vs best peer ({out['best_peer']}): {out['cost_gap_rel']:+.2e} "
              f"relative (criterion <= {COST_TOLERANCE_REL:g}: "
              f"{'met' if out['cost_ok'] else 'NOT met'})")
        print(f"our faster method vs fastest peer ({out['fastest_peer']}): "
              f"{out['time_ratio']:.2f} x (target <= {TIME_RATIO_TARGET:g}: "
              f"{'met' if out['time_ok'] else 'NOT met'})")
    for name, note in out["notes"].items():
        print(f"  {name}: {note}")


if __name__ == "__main__":
    main()
