"""How fast this machine is right now: the median of seven runs of a fixed single-core
workload (a pure-Python loop and twenty 200 x 200 solves) [s].

A virtual machine's speed can vary by the hour with its host's load, and every wall time this
folder reports (and the test suite's) moves with it. Run this before and after a measurement
to tell a faster change from a faster hour: on the 2-core machine of the README it printed
0.030 s before the suite's fastest runs and 0.04-0.06 s around its slow ones.

    python benchmarks/host_speed.py
"""

from __future__ import annotations

import numpy as np

from acmpc_lib.bench.timing import measure


def workload() -> int:
    """The fixed work: 300 000 Python additions and 20 dense solves (about 30-60 ms)."""
    total = 0
    for i in range(300_000):
        total += i * i % 7
    a = np.random.default_rng(0).standard_normal((200, 200))
    for _ in range(20):
        np.linalg.solve(a + 200.0 * np.eye(200), a)
    return total


def host_speed(repeats: int = 7) -> float:
    """Median wall time [s] of :func:`workload` over ``repeats`` runs (no warm-up run)."""
    return measure(workload, repeats=repeats, warmup=0).median_s


if __name__ == "__main__":
    print(f"host speed: {host_speed():.3f} s (fixed single-core workload, median of 7)")
