"""Benchmark 1: the offline solve of task (5.5), our SQP and AL next to CasADi+IPOPT and rai KOMO.

    python benchmarks/bench_ocp.py                 # table: T = 50 in detail, then T = 50, 100, 200
    python benchmarks/bench_ocp.py --json          # one JSON object
    python benchmarks/bench_ocp.py --xi 0.025 --repeats 11 --guess elbow_down --T 50 100 200

Peers come from ``pip install -r benchmarks/requirements.txt`` (rai also needs the Debian
package ``liblapack3``); a missing one is skipped with a note. See ``acmpc_lib.bench.ocp``
for what is timed and how the same problem is posed for every solver. The scaling table
times all solvers interleaved (one solve of each per round) and prints each median and its
ratio to IPOPT measured in the same run, next to the load average of the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform

from acmpc_lib.bench.ocp import (
    COST_TOLERANCE_REL,
    SCALING_T,
    SCALING_TARGETS,
    TIME_RATIO_TARGET,
    compare_ocp,
    ocp_scaling,
)
from acmpc_lib.cli import to_jsonable


def machine(repeats: int) -> dict:
    """Python, CPU, cores, the 1/5/15-minute load average (the machine is shared)."""
    return {"python": platform.python_version(), "cpu": platform.processor(),
            "cores": os.cpu_count(), "load_average": list(os.getloadavg()),
            "repeats": repeats}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--xi", type=float, default=0.025)
    parser.add_argument("--repeats", type=int, default=11)
    parser.add_argument("--guess", default="straight_line")
    parser.add_argument("--T", type=int, nargs="+", default=list(SCALING_T))
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    load_before = os.getloadavg()
    cmp = compare_ocp(args.xi, guess=args.guess, repeats=args.repeats)
    scaling = ocp_scaling(tuple(args.T), xi=args.xi, guess=args.guess, repeats=args.repeats)
    out = cmp.as_dict()
    out["ocp_scaling"] = scaling
    out["machine"] = machine(args.repeats)
    out["machine"]["load_average_before"] = list(load_before)
    if args.json:
        print(json.dumps(to_jsonable(out)))
        return
    fast = cmp.fastest_peer
    print(f"task (5.5), xi = {args.xi}, T = 50, initial guess '{args.guess}', "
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
    print()
    print(f"scaling with T (interleaved, median of {args.repeats}; ratio = time / IPOPT's "
          "in the same run)")
    print(f"{'T':>5s} {'sqp [ms]':>10s} {'al [ms]':>10s} {'al_sqp [ms]':>12s} "
          f"{'ipopt [ms]':>11s} {'komo [ms]':>10s} {'sqp/ip':>7s} {'al/ip':>7s} "
          f"{'al_sqp/ip':>10s} {'its sqp/al/al_sqp/ip':>21s} {'auto':>7s}  target")

    def ms(v):
        return "n/a" if v is None else f"{1e3 * v:.1f}"

    def rx(v):
        return "n/a" if v is None else f"{v:.2f}"

    for i, T in enumerate(scaling["T"]):
        its = "/".join(str(scaling["iterations"][n][i]) for n in ("sqp", "al", "al_sqp",
                                                                  "ipopt"))
        ratios = [scaling["ratio_to_ipopt"][n][i] for n in ("sqp", "al", "al_sqp")]
        best = scaling["best_to_ipopt"][i]
        target = SCALING_TARGETS.get(T)
        verdict = "" if target is None or best is None else \
            f"<= {target:g}: {'met' if best <= target else 'NOT met'} ({best:.2f})"
        print(f"{T:5d} {ms(scaling['sqp_s'][i]):>10s} {ms(scaling['al_s'][i]):>10s} "
              f"{ms(scaling['al_sqp_s'][i]):>12s} {ms(scaling['ipopt_s'][i]):>11s} "
              f"{ms(scaling['komo_s'][i]):>10s} {rx(ratios[0]):>7s} {rx(ratios[1]):>7s} "
              f"{rx(ratios[2]):>10s} {its:>21s} {scaling['auto'][i]:>7s}  {verdict}")
    print("scaled KKT: " + "; ".join(
        f"{n} " + ", ".join("n/a" if v is None else f"{v:.0e}" for v in scaling["kkt_scaled"][n])
        for n in ("sqp", "al", "al_sqp")))
    print("cost vs IPOPT's (relative, negative = ours lower): " + "; ".join(
        f"{n} " + ", ".join("n/a" if v is None else f"{v:+.1e}"
                            for v in scaling["cost_gap_to_ipopt"][n])
        for n in ("sqp", "al", "al_sqp")))
    for name, why in {**scaling["skipped"], **scaling["notes"]}.items():
        print(f"  {name}: {why}")
    la = out["machine"]["load_average"]
    print(f"load average {la[0]:.2f} {la[1]:.2f} {la[2]:.2f} on {os.cpu_count()} cores "
          "(shared machine: compare ratios, not absolute times)")


if __name__ == "__main__":
    main()
