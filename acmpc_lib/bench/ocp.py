"""Benchmark item 1: the offline solve of task (5.5), our solvers next to the peers.

All four solvers start from the same initial guess and every answer is scored by the
library's own :class:`~acmpc_lib.komo.KOMOProblem` (``cost``, ``constraint_violation``), so
"cost" means the same number for everyone. Times are medians of ``repeats`` solves, measured
one after the other in the same process.

The acceptance criteria of issue 8 are computed, not asserted:

* ``cost_gap_rel``: ``(our best cost - best peer cost) / best peer cost`` (must be ``<= 1e-6``);
* ``time_ratio``: ``our faster method's time / fastest peer's time`` (target ``<= 3``).

:func:`ocp_scaling` repeats the comparison for several horizons ``T`` (issue 26.3: at
``T = 50`` and ``T = 200`` the fastest of SQP, AL and AL-then-SQP at most 1.0x IPOPT; it
also reports which one ``solve(method="auto")`` picks and its ratio). Its solvers
are timed *interleaved* (one solve of each in turn, ``repeats`` rounds), so a burst of load
on the shared machine hits all of them alike and the ratios stay meaningful.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.bench import ocp_peers
from acmpc_lib.bench.ocp_peers import (
    IpoptTableOCP,
    PeerResult,
    TableOCPSpec,
    solve_with_ipopt,
    solve_with_rai_komo,
)
from acmpc_lib.bench.timing import measure, ratio
from acmpc_lib.errors import ACMPCError, ProblemDefinitionError
from acmpc_lib.solvers import choose_method, solve
from acmpc_lib.tasks.sliding import TaskConfig, initial_guesses, table_task

OURS = ("sqp", "al", "al_sqp")
PEERS = ("ipopt", "komo")
COST_TOLERANCE_REL = 1e-6
TIME_RATIO_TARGET = 3.0
#: horizons of :func:`ocp_scaling` and the targets of issue 26.3 (fastest of ours / IPOPT;
#: issue 16.3 had asked for 1.5 and 3)
SCALING_T = (50, 100, 200)
SCALING_TARGETS = {50: 1.0, 200: 1.0}
#: a solver whose warm-up solve takes longer is timed once (rai KOMO at T = 200 takes ~8 s)
SLOW_SOLVE_S = 2.0
#: why a peer does not run on an arm: rai KOMO is posed for the two-link arm only
#: (CasADi + IPOPT takes any URDF arm through :func:`acmpc_lib.mpc.nmpc.casadi_contact_point`)
PEERS_TWO_LINK_ONLY = ocp_peers.KOMO_TWO_LINK_ONLY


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
            "sqp_s": t("sqp"), "al_s": t("al"), "al_sqp_s": t("al_sqp"),
            "ipopt_s": t("ipopt"), "komo_s": t("komo"),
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


def _fallback_note(plan) -> str:
    """``""``, or what answered when al_sqp's SQP phase did not converge."""
    fallback = plan.info.get("fallback")
    return f"its SQP phase did not converge, the {fallback.upper()} answered" if fallback else ""


def _ours(name: str, problem, x_init: np.ndarray, repeats: int) -> PeerResult:
    try:
        timing = measure(lambda: solve(problem, method=name, x0=x_init), repeats=repeats,
                         warmup=1)
    except ACMPCError as exc:
        return PeerResult(name, True, status="failed", note=str(exc))
    plan = timing.result
    note = "problem built once; solve() timed (its QP/Newton set-up included)"
    if _fallback_note(plan):
        note += "; " + _fallback_note(plan)
    return PeerResult(name, True, plan.x, problem.cost(plan.x),
                      problem.constraint_violation(plan.x), timing.median_s, timing.samples_s,
                      plan.iterations, f"kkt {plan.kkt.max:.1e}", note=note)


def _task(xi: float, T: int, guess: str, config: TaskConfig | None = None):
    """Task (5.5) at ``xi`` with ``T`` steps: ``(problem, x_init (T, n), peer spec)`` from the
    initial guess named ``guess`` (a key of :func:`~acmpc_lib.tasks.sliding.initial_guesses`).

    ``config``: the task on another arm (default the thesis's two-link task); its ``xi`` and
    ``T`` are replaced. The peer spec (:meth:`TableOCPSpec.from_task`) carries a URDF arm
    itself; its ``arm`` is ``None`` on the two-link arm, the one rai KOMO is posed for."""
    config = replace(TaskConfig() if config is None else config, xi=float(xi), T=int(T))
    guesses = initial_guesses(config)
    if guess not in guesses:
        raise ProblemDefinitionError(f"unknown initial guess '{guess}'.", term="guess",
                                     hint=f"use one of {sorted(guesses)}.")
    return table_task(config), guesses[guess], TableOCPSpec.from_task(config)


def compare_ocp(xi: float = 0.025, *, guess: str = "straight_line", repeats: int = 5,
                peers: tuple[str, ...] = PEERS, ours: tuple[str, ...] = OURS,
                T: int = 50, config: TaskConfig | None = None) -> OCPComparison:
    """Solve task (5.5) at ``xi`` with ours and the peers from one guess; see module doc.

    ``guess`` is a key of :func:`acmpc_lib.tasks.sliding.initial_guesses`; ``T`` the horizon;
    ``config`` the task on another arm (its ``xi`` and ``T`` replaced): IPOPT runs on it, rai
    KOMO does not (:data:`PEERS_TWO_LINK_ONLY`, in :meth:`OCPComparison.skipped`).
    """
    problem, x_init, spec = _task(xi, T, guess, config)

    def yardstick(x: np.ndarray) -> tuple[float, float]:
        return problem.cost(x), problem.constraint_violation(x)

    out = OCPComparison(xi=float(xi), guess=guess)
    for name in ours:
        out.results[name] = _ours(name, problem, x_init, repeats)
    runners = {"ipopt": solve_with_ipopt, "komo": solve_with_rai_komo}
    for name in peers:
        out.results[name] = runners[name](spec, x_init, yardstick, repeats=repeats)
    return out


def ocp_scaling(Ts: tuple[int, ...] = SCALING_T, *, xi: float = 0.025,
                guess: str = "straight_line", repeats: int = 5,
                peers: tuple[str, ...] = PEERS, config: TaskConfig | None = None
                ) -> dict[str, Any]:
    """Median solve times of SQP, AL, IPOPT and rai KOMO on task (5.5) for each ``T``
    (``config``: the task on another arm, as in :func:`compare_ocp`: IPOPT runs on it, rai
    KOMO only on the two-link arm).

    Returns the ``"ocp_scaling"`` object of ``acmpc bench --json``::

        {"xi": float, "T": [...], "sqp_s": [...], "al_s": [...], "al_sqp_s": [...],
         "ipopt_s": [...], "komo_s": [...],
         "ratio_to_ipopt": {"sqp": [...], "al": [...], "al_sqp": [...]},
         "auto": [name per T], "auto_to_ipopt": [...], "best_to_ipopt": [...],
         "cost_gap_to_ipopt": {ours: [(ours - IPOPT's) / IPOPT's cost per T]},
         "iterations": {name: [...]}, "kkt_scaled": {ours: [...]}, "costs": {name: [...]},
         "targets": {"50": 1.0, "200": 1.0}, "repeats": int, "skipped": {name: why},
         "notes": {name@T: what}}

    ``"auto"`` is :func:`~acmpc_lib.solvers.choose_method`'s pick for the problem and
    ``"auto_to_ipopt"`` its ratio; ``"best_to_ipopt"`` the smallest of our ratios.

    ``null`` marks a peer that is not installed (or not asked for) and a solver that
    failed. Every solver starts from the same guess; each round times one solve of each,
    one after the other (interleaved). IPOPT's NLP is built once per ``T`` (not timed),
    rai's KOMO is built inside each timed solve (it has no separate re-solve), as in
    :func:`compare_ocp`.
    """
    if repeats < 1:
        raise ProblemDefinitionError(f"repeats must be >= 1, got {repeats}.", term="repeats")
    names = (*OURS, *PEERS)
    out: dict[str, Any] = {"xi": float(xi), "T": [int(T) for T in Ts],
                           **{f"{n}_s": [] for n in names},
                           "ratio_to_ipopt": {n: [] for n in OURS},
                           "auto": [], "auto_to_ipopt": [], "best_to_ipopt": [],
                           "cost_gap_to_ipopt": {n: [] for n in OURS},
                           "iterations": {n: [] for n in names},
                           "kkt_scaled": {n: [] for n in OURS},
                           "costs": {n: [] for n in names},
                           "targets": {str(k): v for k, v in SCALING_TARGETS.items()},
                           "repeats": int(repeats), "skipped": {}, "notes": {}}
    available = {}
    two_link = config is None or isinstance(config.arm, TwoLinkArm)
    for name in PEERS:
        if name not in peers:
            ok, note = False, "skipped: not asked for"
        elif name == "komo" and not two_link:
            ok, note = False, PEERS_TWO_LINK_ONLY
        else:
            ok, note = ocp_peers.peer_available(name)
        available[name] = ok
        if not ok:
            out["skipped"][name] = note
    for T in Ts:
        problem, x_init, spec = _task(xi, int(T), guess, config)
        runners: dict[str, Any] = {
            n: (lambda n=n, p=problem, x=x_init: solve(p, method=n, x0=x)) for n in OURS}
        if available["ipopt"]:
            nlp = IpoptTableOCP(spec)
            runners["ipopt"] = lambda nlp=nlp, x=x_init: nlp.solve(x)
        if available["komo"]:
            from acmpc_lib.bench.ocp_peers import _in_temp_dir, _solve_rai

            def komo(spec=spec, x=x_init):
                with _in_temp_dir():
                    return _solve_rai(spec, x, 1e-4, 1e-8)
            runners["komo"] = komo
        samples: dict[str, list[float]] = {n: [] for n in runners}
        results: dict[str, Any] = {}
        failed: set[str] = set()
        once: set[str] = set()
        for name, fn in runners.items():  # warm-up (and the answer we score)
            try:
                t0 = time.perf_counter()
                results[name] = fn()
                warm = time.perf_counter() - t0
            except ACMPCError as exc:
                failed.add(name)
                out["skipped"][f"{name}@T={T}"] = f"failed: {exc}"
                continue
            if warm > SLOW_SOLVE_S and repeats > 1:  # keep the quick bench quick
                once.add(name)
                samples[name].append(warm)
                out["notes"][f"{name}@T={T}"] = (f"timed once ({warm:.1f} s > "
                                                 f"{SLOW_SOLVE_S:g} s, no warm-up)")
        for _ in range(repeats):
            for name, fn in runners.items():
                if name in failed or name in once:
                    continue
                t0 = time.perf_counter()
                fn()
                samples[name].append(time.perf_counter() - t0)
        for name in names:
            ok = name in runners and name not in failed
            out[f"{name}_s"].append(float(np.median(samples[name])) if ok else None)
            if not ok:
                out["iterations"][name].append(None)
                out["costs"][name].append(None)
                if name in OURS:
                    out["kkt_scaled"][name].append(None)
                continue
            res = results[name]
            if name in OURS and _fallback_note(res):
                out["notes"][f"{name}@T={T}"] = _fallback_note(res)
            if name in OURS:
                out["iterations"][name].append(int(res.iterations))
                out["costs"][name].append(float(res.cost))
                out["kkt_scaled"][name].append(float(res.kkt.scaled_max))
            else:
                x, iters = res[0], res[1]
                out["iterations"][name].append(int(iters))
                out["costs"][name].append(float(problem.cost(x)))
        ip, ip_cost = out["ipopt_s"][-1], out["costs"]["ipopt"][-1]
        for name in OURS:
            t, c = out[f"{name}_s"][-1], out["costs"][name][-1]
            out["ratio_to_ipopt"][name].append(None if t is None or ip is None
                                               else ratio(t, ip))
            out["cost_gap_to_ipopt"][name].append(
                None if c is None or ip_cost is None else (c - ip_cost) / abs(ip_cost))
        auto = choose_method(problem)
        ratios = [out["ratio_to_ipopt"][n][-1] for n in OURS]
        out["auto"].append(auto)
        out["auto_to_ipopt"].append(out["ratio_to_ipopt"][auto][-1])
        out["best_to_ipopt"].append(min((r for r in ratios if r is not None), default=None))
    return out
