"""Independent references for the cost-to-go tests: dense KKT solves of LQ KOMO problems.

Nothing here uses :mod:`acmpc_lib.mpc.cost_to_go`; it works on the global stacked residuals of
:meth:`KOMOProblem.evaluate` (exact for affine features), so it can catch mistakes in the
stage models and in the recursion.
"""

from __future__ import annotations

import numpy as np

from acmpc_lib.komo import AffineFeature, Difference, KOMOProblem, cost, equality, position
from acmpc_lib.solvers.plan import Plan, kkt_residuals


def random_lq_problem(k: int, *, n: int = 2, T: int = 9, seed: int = 0) -> KOMOProblem:
    """An equality-constrained LQ problem of order ``k`` with random data.

    k-th difference cost at every step, random affine costs at a few steps, a waypoint
    equality in the middle, final position and (for k >= 1) final velocity equalities.
    """
    rng = np.random.default_rng(seed)
    prefix = rng.normal(size=(k, n))
    terms = [
        cost("smooth", Difference(k, n), range(T), weight=1.0 + rng.random()),
        cost("pull", position(n), [1, T // 3], weight=0.3, target=rng.normal(size=n)),
        cost("mix", AffineFeature(rng.normal(size=(n, (k + 1) * n)), rng.normal(size=n),
                                  order=k, n=n), [0, T // 2 + 1], weight=0.5),
        equality("waypoint", position(n), T // 2, target=rng.normal(size=n)),
        equality("final_position", position(n), T - 1, target=rng.normal(size=n)),
        equality("final_velocity", Difference(1, n), T - 1, scale=2.0),
    ]
    return KOMOProblem(T, prefix, terms, name=f"lq_k{k}")


def kkt_plan(problem: KOMOProblem, *, nu: float | None = None) -> Plan:
    """The exact solution of an equality-constrained LQ problem with its multipliers."""
    x0 = np.zeros((problem.T, problem.n))
    ev = problem.evaluate(x0)
    Jr, Jh = ev.Jr.toarray(), ev.Jh.toarray()
    m = Jh.shape[0]
    kkt = np.block([[2.0 * Jr.T @ Jr, Jh.T], [Jh, np.zeros((m, m))]])
    sol = np.linalg.solve(kkt, np.concatenate([-2.0 * Jr.T @ ev.r, -ev.h]))
    x = sol[:problem.num_vars].reshape(problem.T, problem.n)
    kappa, lam = sol[problem.num_vars:], np.zeros(problem.num_ineq)
    return Plan(problem, x, lam, kappa, problem.cost(x),
                kkt_residuals(problem, x, lam, kappa), "dense-kkt", nu=nu)


def remaining_optimum(problem: KOMOProblem, plan: Plan, t: int, z: np.ndarray, *,
                      mode: str, nu: float = 0.0) -> tuple[float, np.ndarray]:
    """Optimal cost of the remaining problem ``s = t .. T-1`` given ``z = x_{t-k:t-1}``.

    ``mode="penalised"``: ``sum ||r_s||^2 + kappa*^T h_s + nu ||h_s||^2``, unconstrained;
    ``"fixed"``: the same with ``nu = 0``; ``"exact"``: ``sum ||r_s||^2`` s.t. ``h_s = 0``.
    Returns ``(cost, x_{t:T-1})``. Built from the global Jacobians, not from stage models.
    """
    k, n, T = problem.k, problem.n, problem.T
    z = np.asarray(z, float).reshape(k, n)
    prefix = problem.prefix.copy()
    x = plan.x.copy()
    for j in range(k):
        s = t - k + j
        if s < 0:
            prefix[s + k] = z[j]
        else:
            x[s] = z[j]
    prob = problem.with_terms(problem.terms, prefix=prefix)
    ev = prob.evaluate(x)
    rows = {kind: np.concatenate([np.arange(b.start, b.stop) for b in prob.row_blocks(kind)
                                  if b.t >= t] or [np.zeros(0, int)]).astype(int)
            for kind in ("cost", "eq")}
    cols = np.arange(t * n, T * n)
    r, Jr = ev.r[rows["cost"]], ev.Jr.toarray()[rows["cost"]][:, cols]
    h, Jh = ev.h[rows["eq"]], ev.Jh.toarray()[rows["eq"]][:, cols]
    kap = plan.kappa[rows["eq"]]
    if mode == "exact":
        m = h.size
        kkt = np.block([[2.0 * Jr.T @ Jr, Jh.T], [Jh, np.zeros((m, m))]])
        sol = np.linalg.lstsq(kkt, np.concatenate([-2.0 * Jr.T @ r, -h]), rcond=1e-12)[0]
        dy = sol[:cols.size]
        assert np.max(np.abs(h + Jh @ dy), initial=0.0) < 1e-9, "z violates A_t z = b_t"
        res = r + Jr @ dy
        value = float(res @ res)
    else:
        w = nu if mode == "penalised" else 0.0
        Hy = 2.0 * Jr.T @ Jr + 2.0 * w * Jh.T @ Jh
        gy = 2.0 * Jr.T @ r + Jh.T @ kap + 2.0 * w * Jh.T @ h
        dy = np.linalg.solve(Hy, -gy)
        res, hh = r + Jr @ dy, h + Jh @ dy
        value = float(res @ res + kap @ hh + w * hh @ hh)
    return value, (x[t:].ravel() + dy).reshape(T - t, n)
