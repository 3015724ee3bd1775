"""Forward shooting with the ACMPC step (thesis 5.1 (5.3), 5.2.3, Fig. 5.1/5.4/5.5).

Shooting runs the controller on a perfect model: at step ``t`` the prefix is the last ``k``
outputs of the previous steps (the initial prefix for ``t < k``), and the step's ``x_t`` is
taken as reached exactly. No simulator, no noise: what remains is the effect of the horizon
``H``, the cost-to-go approximation and the tube weight ``rho``. The trajectory is scored
with the plan's own problem (same terms, the shooting's initial prefix).

    result = forward_shoot(ACMPC(plan, ctg, MPCConfig(H=5)))
    sweep = shooting_sweep(plan, ctg, Hs=range(1, 51), rho=0.0)   # Fig. 5.4
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.mpc import ACMPC, CompiledSteps, MPCConfig, MPCStats, SharedTail
from acmpc_lib.mpc.cost_to_go import CostToGo
from acmpc_lib.solvers.plan import Plan


@dataclass
class ShootingResult:
    """One forward shooting run.

    Attributes
    ----------
    x: ``(T, n)`` the shot trajectory ``x_0 .. x_{T-1}``.
    prefix: ``(k, n)`` the initial prefix used.
    cost: objective of the plan's problem at ``x`` (with this prefix).
    max_constraint_violation: ``max(max(g, 0), |h|)`` of that problem at ``x``.
    fallbacks: steps answered by the controller's fallback.
    stats: the controller's per-step statistics.
    H, rho: the horizon and tube weight used.
    """

    x: np.ndarray
    prefix: np.ndarray
    cost: float
    max_constraint_violation: float
    fallbacks: int
    stats: MPCStats
    H: int
    rho: float


def forward_shoot(controller: ACMPC | Callable[[], ACMPC],
                  prefix: np.ndarray | None = None) -> ShootingResult:
    """Shoot ``x_0 .. x_{T-1}`` with ``controller`` (or a factory returning a fresh one).

    ``prefix``: ``(k, n)`` initial ``x_{-k:-1}``; default the problem's own prefix. The
    controller is reset first, so its ``stats`` describe exactly this run.
    """
    ctrl = controller() if callable(controller) and not isinstance(controller, ACMPC) \
        else controller
    if not isinstance(ctrl, ACMPC):
        raise ProblemDefinitionError(
            f"forward_shoot needs an ACMPC controller or a factory of one, got "
            f"{type(ctrl).__name__}.", term="controller")
    problem = ctrl.problem
    k, n, T = problem.k, problem.n, problem.T
    start = problem.prefix if prefix is None else np.asarray(prefix, dtype=float)
    if start.shape != (k, n) or not np.all(np.isfinite(start)):
        raise ProblemDefinitionError(
            f"the initial prefix must be a finite ({k}, {n}) array, got shape {start.shape}.",
            term="prefix", hint="pass x_{-k:-1}, oldest first.")
    ctrl.setup()
    ctrl.reset()
    ext = np.empty((k + T, n))
    ext[:k] = start
    for t in range(T):
        ext[k + t] = ctrl.make_step(t, ext[t:t + k]).x
    x = ext[k:].copy()
    scored = problem if prefix is None else problem.with_terms(problem.terms, prefix=start)
    stats = ctrl.stats
    return ShootingResult(x, start.copy(), scored.cost(x), scored.constraint_violation(x),
                          stats.fallback_count, stats, ctrl.H, ctrl.config.rho)


@dataclass
class ShootingSweep:
    """Forward shooting over several horizons (Fig. 5.4 / 5.5).

    ``Hs (m,)``; ``cost``, ``max_constraint_violation``, ``fallbacks`` ``(m,)`` one entry per
    horizon; ``plan_cost`` the direct solution's cost for comparison; ``results`` the runs.
    """

    Hs: np.ndarray
    cost: np.ndarray
    max_constraint_violation: np.ndarray
    fallbacks: np.ndarray
    plan_cost: float
    results: list[ShootingResult]

    def as_dict(self) -> dict[str, Any]:
        return {"H": self.Hs.tolist(), "cost": self.cost.tolist(),
                "max_constraint_violation": self.max_constraint_violation.tolist(),
                "fallbacks": self.fallbacks.tolist(), "plan_cost": self.plan_cost}


def _shoot_one(plan: Plan, cost_to_go: CostToGo, config: MPCConfig,
               prefix: np.ndarray | None, tail: SharedTail | None = None,
               compiled: CompiledSteps | None = None) -> ShootingResult:
    return forward_shoot(ACMPC(plan, cost_to_go, config, shared_tail=tail,
                               compiled=compiled), prefix)


def shooting_sweep(plan: Plan, cost_to_go: CostToGo, Hs: Iterable[int], rho: float = 0.0, *,
                   prefix: np.ndarray | None = None, n_jobs: int = 1,
                   compiled: CompiledSteps | None = None, **config: Any) -> ShootingSweep:
    """Forward-shoot for every horizon in ``Hs`` (chapter 6 / Fig. 5.4).

    ``rho`` is the tube weight (the thesis neglects it in 5.2.3: default 0). Other keyword
    arguments go to :class:`MPCConfig`; the default back-end is the cvxpy teaching path
    (``backend="clarabel"``: the same QP assembled directly). The horizons share their
    shrinking tail steps (:class:`~acmpc_lib.mpc.SharedTail`: the step at ``t`` with
    ``t + H >= T`` is the same QP for every such ``H``), built once per sweep, and on the
    cvxpy back-end their compiled step problems (:class:`~acmpc_lib.mpc.CompiledSteps`); the
    results are those of separate controllers, bit for bit. ``n_jobs > 1`` runs horizons in
    parallel with joblib (each run then builds its own steps). ``compiled``: the caller's
    :class:`~acmpc_lib.mpc.CompiledSteps` (default :meth:`CompiledSteps.default
    <acmpc_lib.mpc.CompiledSteps.default>`): used here with ``n_jobs = 1``;
    with ``n_jobs > 1`` each run gets an empty one on its folder, if it has one.
    """
    compiled = CompiledSteps.checked(compiled)
    Hs = np.asarray(list(Hs), dtype=int)
    if Hs.size == 0:
        raise ProblemDefinitionError("no horizons given.", term="Hs", hint="e.g. range(1, 51).")
    config.setdefault("backend", "cvxpy")
    configs = [MPCConfig(H=int(H), rho=rho, **config) for H in Hs]
    if compiled is None and config["backend"] == "cvxpy":  # no folder for the other paths
        compiled = CompiledSteps.default()
    if n_jobs == 1:
        tail = SharedTail()  # one for all the horizons
        results = [_shoot_one(plan, cost_to_go, c, prefix, tail, compiled) for c in configs]
    else:
        from joblib import Parallel, delayed

        fresh = None if compiled is None or compiled.directory is None else compiled.fresh()
        results = Parallel(n_jobs=n_jobs)(delayed(_shoot_one)(plan, cost_to_go, c, prefix,
                                                              None, fresh)
                                          for c in configs)
    return ShootingSweep(Hs, np.array([r.cost for r in results]),
                         np.array([r.max_constraint_violation for r in results]),
                         np.array([r.fallbacks for r in results]), float(plan.cost), results)
