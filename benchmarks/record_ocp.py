"""Record benchmark 1 for chapter 10: ``data/benchmarks/ocp_offline_solve.json`` (task (5.5)
at T = 50, our solvers and the peers) and ``data/benchmarks/ocp_scaling.json`` (T = 50, 100,
200, interleaved), each with the machine, the package versions, the load average and the host's
speed (:mod:`host_speed`) before and after.

    pip install -r benchmarks/requirements.txt     # the peers: casadi (IPOPT), robotic (rai KOMO)
    python benchmarks/record_ocp.py [--repeats 11] [--out-dir data/benchmarks]

The files are recordings, labelled as such in their ``_about``: the notebooks read them and
never recompute them (the peers are not part of the course environment).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
from importlib import metadata
from pathlib import Path

from host_speed import host_speed

from acmpc_lib.bench.ocp import compare_ocp, ocp_scaling
from acmpc_lib.cli import to_jsonable

PACKAGES = ("casadi", "robotic", "cvxpy", "clarabel", "piqp", "numpy", "scipy")


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _cpu() -> str:
    """The processor's model name (``platform.processor()`` is empty on some Linux builds)."""
    name = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return name


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=11)
    parser.add_argument("--xi", type=float, default=0.025)
    parser.add_argument("--out-dir", type=Path,
                        default=Path(__file__).resolve().parents[1] / "data" / "benchmarks")
    args = parser.parse_args()
    speed_before, load_before = host_speed(), os.getloadavg()
    cmp = compare_ocp(args.xi, repeats=args.repeats).as_dict()
    scaling = ocp_scaling(xi=args.xi, repeats=args.repeats)
    speed_after, load_after = host_speed(), os.getloadavg()
    machine = {"cpu": _cpu(), "cores": os.cpu_count(),
               "python": platform.python_version(),
               "packages": {n: _version(n) for n in PACKAGES},
               "load_average_1_5_15min_before": [round(v, 2) for v in load_before],
               "load_average_1_5_15min_after": [round(v, 2) for v in load_after],
               "host_speed_s_before_after": [round(speed_before, 3), round(speed_after, 3)],
               "_note": "shared 2-core machine; absolute times vary by 2x or more between "
                        "runs (host_speed: the median of a fixed single-core workload, "
                        "benchmarks/host_speed.py), the ratios to IPOPT measured in the same "
                        "run (interleaved for ocp_scaling) less"}
    today = datetime.date.today().isoformat()
    command = f"benchmarks/record_ocp.py --repeats {args.repeats}"
    offline = {
        "_about": f"RECORDED MEASUREMENT (not recomputed by the notebooks): {command}, the "
                  f"offline solve of task (5.5) at xi = {args.xi:g}, T = 50, by our SQP (PIQP "
                  "QPs of fixed banded structure), AL (banded Newton) and AL-then-SQP "
                  "(al_sqp) and by CasADi+IPOPT and rai KOMO (benchmarks/requirements.txt). "
                  f"Times are medians [s] of {args.repeats} solves from the same initial "
                  "guess, measured one after the other in one process on a shared machine; "
                  "costs are scored by the library's KOMOProblem.",
        "recorded": today, "machine_description": machine, **cmp}
    scaled = {
        "_about": f"RECORDED MEASUREMENT: the 'ocp_scaling' object of {command} (the same "
                  f"layout as acmpc bench --json): task (5.5), xi = {args.xi:g}, straight-line "
                  "guess, T = 50, 100, 200; every solver timed interleaved (one solve of each "
                  f"per round, {args.repeats} rounds after a warm-up), medians [s]; "
                  "ratio_to_ipopt = our time / IPOPT's in the same run; auto = the library's "
                  "pick (solve(method='auto')); kkt_scaled = the largest scaled KKT residual "
                  "of our plans; iterations as each solver counts them (al_sqp: its SQP "
                  "iterations after two AL outer iterations; rai: evaluations). Targets of "
                  "issue 26.3: the fastest of ours at most 1.0x IPOPT at T = 50 and 200.",
        "recorded": today, "machine_description": machine, **scaling}
    args.out_dir.mkdir(parents=True, exist_ok=True)
    for name, obj in (("ocp_offline_solve.json", offline), ("ocp_scaling.json", scaled)):
        path = args.out_dir / name
        path.write_text(json.dumps(to_jsonable(obj), indent=1) + "\n")
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
