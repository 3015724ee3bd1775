"""Benchmark item 1: the offline solve of task (5.5), our solvers next to the peers.

All four solvers start from the same initial guess and every answer is scored by the
library's own :class:`~acmpc_lib.komo.KOMOProblem` (``cost``, ``constraint_violation``), so
"cost" means the same number for everyone. Times are medians of ``repeats`` solves, measured
one after the other in the same process.

The acceptance criteria of issue 8 are computed, not asserted:

* ``cost_gap_rel``: ``(our best cost - best peer cost) / best peer cost`` (must be ``<= 1e-6``);
* ``time_ratio``: ``our faster method's time / fastest peer's time`` (target ``<= 3``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from acmpc_lib.bench.ocp_peers import (
    PeerResult,
    TableOCPSpec,
    solve_with_ipopt,
    solve_with_rai_komo,
)
from acmpc_lib.bench.timing import measure, ratio
from acmpc_lib.errors import ACMPCError, ProblemDefinitionError
from acmpc_lib.solvers import solve
from acmpc_lib.tasks.sliding import TaskConfig, initial_guesses, table_task

OURS = ("sqp", "al")
PEERS = ("ipopt", "komo")
COST_TOLERANCE_REL = 1e-6
TIME_RATIO_TARGET = 3.0


@dataclass
class OCPComparison:
    """The outcome of :func:`compare_ocp`.

    Attributes
    ----------
    xi: pull-to-table weight of the task solved.
    guess: name of the common initial guess.
    results: ``{name: PeerResult}`` for ``sqp``, ``al``, ``ipopt``, ``komo``.
    """

    xi: float
    guess: str
    results: dict[str, PeerResult] = field(default_factory=dict)

    def _available(self, names: tuple[str, ...]) -> list[PeerResult]:
        return [self.results[n] for n in names
                if n in self.results and self.results[n].available
                and self.results[n].cost is not None]

    @property
    def best_peer(self) -> PeerResult | None:
        """The peer with the lowest cost (``None`` when no peer ran)."""
        peers = self._available(PEERS)
        return min(peers, key=lambda r: r.cost) if peers else None

    @property
    def fastest_peer(self) -> PeerResult | None:
        peers = self._available(PEERS)
        return min(peers, key=lambda r: r.time_s) if peers else None

    @property
    def fastest_ours(self) -> PeerResult | None:
        ours = self._available(OURS)
        return min(ours, key=lambda r: r.time_s) if ours else None

    @property
    def cost_gap_rel(self) -> float | None:
        """Relative excess of our best cost over the best peer's (negative = we are lower)."""
        ours, peer = self._available(OURS), self.best_peer
        if not ours or peer is None:
            return None
        best = min(r.cost for r in ours)
        return (best - peer.cost) / abs(peer.cost)

    @property
    def time_ratio(self) -> float | None:
        """Our faster method's median time over the fastest peer's."""
        ours, peer = self.fastest_ours, self.fastest_peer
        return None if ours is None or peer is None else ratio(ours.time_s, peer.time_s)

    def skipped(self) -> dict[str, str]:
        """``{peer: note}`` for every peer that did not run."""
        return {n: r.note for n, r in self.results.items() if not r.available}

    def as_dict(self) -> dict[str, Any]:
        """The JSON layout of ``acmpc bench``'s ``"ocp"`` entry (plus details)."""
        def t(name: str) -> float | None:
            r = self.results.get(name)
            return r.time_s if r is not None and r.available else None

        def c(name: str) -> float | None:
            r = self.results.get(name)
            return r.cost if r is not None and r.available else None

        best, fast = self.best_peer, self.fastest_peer
        return {
            "xi": self.xi, "guess": self.guess,
            "sqp_s": t("sqp"), "al_s": t("al"), "ipopt_s": t("ipopt"), "komo_s": t("komo"),
            "costs": {n: c(n) for n in (*OURS, *PEERS)},
            "violations": {n: (r.violation if r.available else None)
                           for n, r in self.results.items()},
            "iterations": {n: (r.iterations if r.available else None)
                           for n, r in self.results.items()},
            "best_peer": best.name if best else None,
            "fastest_peer": fast.name if fast else None,
            "cost_gap_rel": self.cost_gap_rel,
            "cost_ok": None if self.cost_gap_rel is None
            else bool(self.cost_gap_rel <= COST_TOLERANCE_REL),
            "time_ratio": self.time_ratio,
            "time_ok": None if self.time_ratio is None
            else bool(self.time_ratio <= TIME_RATIO_TARGET),
            "skipped": self.skipped(),
            "notes": {n: r.note for n, r in self.results.items() if r.available and r.note},
        }


def _ours(name: str, problem, x_init: np.ndarray, repeats: int) -> PeerResult:
    try:
        timing = measure(lambda: solve(problem, method=name, x0=x_init), repeats=repeats,
                         warmup=1)
    except ACMPCError as exc:
        return PeerResult(name, True, status="failed", note=str(exc))
    plan = timing.result
    return PeerResult(name, True, plan.x, problem.cost(plan.x),
                      problem.constraint_violation(plan.x), timing.median_s, timing.samples_s,
                      plan.iterations, f"kkt {plan.kkt.max:.1e}",
                      note="problem built once; solve() timed (its QP/Newton set-up included)")


def compare_ocp(xi: float = 0.025, *, guess: str = "straight_line", repeats: int = 5,
                peers: tuple[str, ...] = PEERS, ours: tuple[str, ...] = OURS) -> OCPComparison:
    """Solve task (5.5) at ``xi`` with ours and the peers from one guess; see module doc.

    ``guess`` is a key of :func:`acmpc_lib.tasks.sliding.initial_guesses`.
    """
    config = TaskConfig(xi=xi)
    guesses = initial_guesses(config)
    if guess not in guesses:
        raise ProblemDefinitionError(f"unknown initial guess '{guess}'.", term="guess",
                                     hint=f"use one of {sorted(guesses)}.")
    x_init = guesses[guess]
    problem = table_task(config)
    spec = TableOCPSpec.from_task(config)

    def yardstick(x: np.ndarray) -> tuple[float, float]:
        return problem.cost(x), problem.constraint_violation(x)

    out = OCPComparison(xi=float(xi), guess=guess)
    for name in ours:
        out.results[name] = _ours(name, problem, x_init, repeats)
    runners = {"ipopt": solve_with_ipopt, "komo": solve_with_rai_komo}
    for name in peers:
        out.results[name] = runners[name](spec, x_init, yardstick, repeats=repeats)
    return out
