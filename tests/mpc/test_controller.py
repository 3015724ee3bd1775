"""Tests of the ACMPC step (acmpc_lib.mpc): DPP, caching, back-end agreement, exactness.

Every expected value is computed by another method (a dense KKT solve, the offline SQP
solver, the cost-to-go's own value function, another QP solver), never copied.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from acmpc_lib.errors import FallbackWarning, NonConvexTermError, ProblemDefinitionError
from acmpc_lib.mpc import ACMPC, MPCConfig
from acmpc_lib.mpc.cost_to_go import build_cost_to_go
from acmpc_lib.solvers import solve
from tests.lq_reference import kkt_plan, random_lq_problem
from tests.mpc_toy import curve_guess, curve_problem


@pytest.fixture(scope="module")
def curve():
    problem = curve_problem()
    plan = solve(problem, "al", x0=curve_guess())
    return plan, build_cost_to_go(problem, plan, mode="penalised")


@pytest.fixture(scope="module")
def lq():
    problem = random_lq_problem(2, T=9, seed=3)
    plan = kkt_plan(problem)
    return plan, build_cost_to_go(problem, plan, mode="exact")


def _plan_prefix(plan, t):
    """The plan's own prefix x*_{t-k:t-1}."""
    return plan.problem.extended(plan.x)[t:t + plan.problem.k]


# ---------------------------------------------------------------------- cvxpy path
def test_cvxpy_problem_is_dpp_and_uses_parameters(curve):
    plan, ctg = curve
    ctrl = ACMPC(plan, ctg, MPCConfig(H=4, backend="cvxpy"))
    ctrl.make_step(2, _plan_prefix(plan, 2))
    problem = ctrl._work[2].step.problem
    assert problem.is_dpp()
    names = {p.name() for p in problem.parameters()}
    assert any(n.startswith("J") and "pull_to_curve" in n for n in names)  # linearized
    assert not any(n.startswith("J") and "acceleration" in n for n in names)  # constant


def test_steps_do_not_recanonicalise(curve, monkeypatch):
    plan, ctg = curve
    ctrl = ACMPC(plan, ctg, MPCConfig(H=3, backend="cvxpy")).setup()
    calls = []
    from cvxpy.reductions.dcp2cone import cone_matrix_stuffing as cms

    original = cms.ConeMatrixStuffing.apply

    def spy(self, problem):
        calls.append(1)
        return original(self, problem)

    monkeypatch.setattr(cms.ConeMatrixStuffing, "apply", spy)
    for t in range(plan.problem.T):
        r = ctrl.make_step(t, _plan_prefix(plan, t) + 0.01)
        assert not r.used_fallback
    assert calls == []  # only numbers changed; cvxpy compiled each structure at setup


def _compiled_vs_problem_solve(plan, ctg, extra_cost, linearization):
    ctrl = ACMPC(plan, ctg, MPCConfig(H=4, rho=0.5, extra_cost=extra_cost,
                                      linearization=linearization)).setup()
    worst = 0.0
    for t in (0, 3, 7, plan.problem.T - 2):
        prefix = _plan_prefix(plan, t) + np.array([0.02, -0.03])
        r = ctrl.make_step(t, prefix)
        assert not r.used_fallback
        ws = ctrl._work[t]
        _, values, q_lin, extra = ctrl._prepare(t, prefix, None)
        ws.step.set_values(values, q_lin, ctrl.slack_weight, ctrl.config.slack_quadratic)
        ref = ws.step.solve_reference(extra, ctrl._solver_options)  # cvxpy's public API
        assert ref.success
        worst = max(worst, float(np.max(np.abs(r.prediction.ravel() - ref.y[:r.prediction.size]))))
        assert abs(r.objective - ref.objective) < 1e-9 * max(1.0, abs(ref.objective))
    return worst


@pytest.mark.parametrize("linearization", ["plan", "previous"])
def test_compiled_cvxpy_path_matches_problem_solve(curve, linearization):
    """The fast path drives cvxpy's compiled maps; it must equal Problem.solve (1e-9).

    If a cvxpy upgrade changes its internals, this fails loudly instead of drifting.
    """
    plan, ctg = curve
    assert _compiled_vs_problem_solve(plan, ctg, None, linearization) < 1e-9
    term = lambda x: 0.3 * cp.sum_squares(x[:, 1] - 0.2) + 0.1 * cp.norm1(x[:, 0])  # noqa: E731
    assert _compiled_vs_problem_solve(plan, ctg, term, linearization) < 1e-9


def test_compiled_maps_equal_cvxpys_problem_data(curve):
    """P, q, A, b from the parameter vector equal cvxpy's own apply_parameters."""
    import scipy.sparse as sps

    plan, ctg = curve
    ctrl = ACMPC(plan, ctg, MPCConfig(H=4, extra_cost=lambda x: cp.norm1(x[:, 1]))).setup()
    t = 3
    prefix = _plan_prefix(plan, t) + 0.05
    ws = ctrl._work[t]
    _, values, q_lin, extra = ctrl._prepare(t, prefix, None)
    p = ws._parameters(values, q_lin)
    maps = ws.maps
    P, A = maps.matrices(p)
    q, b, d = maps.vectors(p)
    ws.step.set_values(values, q_lin, ctrl.slack_weight, ctrl.config.slack_quadratic)
    data, _, inv = ws.step.problem.get_problem_data(cp.CLARABEL)
    n = maps.n_var
    P_ref = sps.triu(data["P"]).toarray()
    P_ours = sps.csc_matrix((P, maps.P_indices, maps.P_indptr), shape=(n, n)).toarray()
    A_ours = sps.csc_matrix((A, maps.A_indices, maps.A_indptr), shape=(maps.m, n)).toarray()
    assert np.max(np.abs(P_ours - P_ref)) < 1e-12
    assert np.max(np.abs(A_ours - data["A"].toarray())) < 1e-12
    assert np.max(np.abs(q - data["c"])) < 1e-12 and np.max(np.abs(b - data["b"])) < 1e-12
    assert abs(d - inv[-1]["offset"]) < 1e-12


def test_clarabel_sees_the_direct_size_after_eliminating_cvxpys_residuals(curve):
    """cvxpy's auxiliary residual variables (t = J w + c of each sum_squares) are
    eliminated exactly: Clarabel gets as many variables and rows as the direct QP; a
    student's norm1 keeps its own auxiliary variables (2 per term entry, in inequalities)."""
    plan, ctg = curve
    direct = ACMPC(plan, ctg, MPCConfig(H=4, backend="clarabel")).setup()
    plain = ACMPC(plan, ctg, MPCConfig(H=4)).setup()
    with_term = ACMPC(plan, ctg, MPCConfig(H=4, extra_cost=lambda x: cp.norm1(x[:, 1])))
    with_term.setup()
    for t in (0, 5, plan.problem.T - 1):
        red = plain._work[t].reduction
        assert len(red.K) == direct._work[t].structure.n_y
        assert len(red.O) == direct._work[t].structure.K.shape[0]
        L = min(4, plan.problem.T - t)
        assert len(with_term._work[t].reduction.K) >= len(red.K) + L


def test_extra_cost_changes_the_step(curve):
    """A student term pulling x[:, 1] down moves x_t down (and costs objective)."""
    plan, ctg = curve
    t = 3
    prefix = _plan_prefix(plan, t)
    plain = ACMPC(plan, ctg, MPCConfig(H=4)).make_step(t, prefix)
    term = ACMPC(plan, ctg, MPCConfig(H=4, extra_cost=lambda x: 5.0 * cp.sum(x[:, 1])))
    pulled = term.make_step(t, prefix)
    assert pulled.x[1] < plain.x[1] - 1e-4


# ---------------------------------------------------------------------- workspaces
BACKENDS = [("cvxpy", "clarabel"), ("clarabel", "clarabel"), ("qpsolvers", "daqp"),
            ("qpsolvers", "piqp")]


def _run(plan, ctg, backend, solver, H=4, order=None, noise=0.01, **kw):
    ctrl = ACMPC(plan, ctg, MPCConfig(H=H, backend=backend, solver=solver, rho=0.5, **kw))
    T, k = plan.problem.T, plan.problem.k
    rng = np.random.default_rng(7)
    prefixes = [_plan_prefix(plan, t) + noise * rng.normal(size=(k, plan.problem.n))
                for t in range(T)]
    out = {}
    for t in (range(T) if order is None else order):
        out[t] = ctrl.make_step(t, prefixes[t]).prediction
    return out, ctrl


@pytest.mark.parametrize("backend, solver", BACKENDS)
def test_runs_are_bit_identical_whatever_ran_before(curve, backend, solver):
    """Same run twice, other controllers in between, steps in another order: same bits."""
    plan, ctg = curve
    first, _ = _run(plan, ctg, backend, solver)
    for b, s in BACKENDS:  # other controllers of the same problem structure in between
        _run(plan, ctg, b, s, noise=0.05)
        _run(plan, ctg, b, s, H=7)
    again, ctrl = _run(plan, ctg, backend, solver)
    backwards, _ = _run(plan, ctg, backend, solver,
                        order=list(reversed(range(plan.problem.T))))
    for t, pred in first.items():
        assert np.array_equal(pred, again[t]), t
        assert np.array_equal(pred, backwards[t]), t
    # the same controller reused for another run, then the first run's steps again
    for t in range(plan.problem.T):
        ctrl.make_step(t, _plan_prefix(plan, t) + 0.03)
    ctrl.reset()
    rng = np.random.default_rng(7)
    k, n = plan.problem.k, plan.problem.n
    for t in range(plan.problem.T):
        prefix = _plan_prefix(plan, t) + 0.01 * rng.normal(size=(k, n))
        assert np.array_equal(ctrl.make_step(t, prefix).prediction, first[t]), t


def test_two_controllers_share_no_solver_state(curve):
    plan, ctg = curve
    a = ACMPC(plan, ctg, MPCConfig(H=4, backend="clarabel")).setup()
    b = ACMPC(plan, ctg, MPCConfig(H=4, backend="clarabel")).setup()
    assert not {id(w.solver) for w in a._work} & {id(w.solver) for w in b._work}
    assert not {id(s) for s in a._structures.values()} & {id(s) for s in b._structures.values()}
    import acmpc_lib.mpc.controller as mod

    assert not hasattr(mod, "_STRUCTURES")


# ---------------------------------------------------------------------- solver faults
class _FakeClarabel:
    """Stands in for a clarabel solver: ``update`` accepted, ``solve`` as scripted."""

    def __init__(self, n, mode):
        self.n, self.mode = n, mode

    def update(self, **kw):
        pass

    def solve(self):
        from types import SimpleNamespace

        if self.mode == "raise":
            raise RuntimeError("boom inside the solver")
        return SimpleNamespace(status="Solved", x=[np.nan] * self.n, obj_val=0.0, iterations=3)


class _FakeDaqp:
    def __init__(self, n, mode):
        self.n, self.mode = n, mode

    def update(self, **kw):
        pass

    def solve(self):
        if self.mode == "raise":
            raise RuntimeError("boom inside the solver")
        return np.full(self.n, np.nan), 0.0, 1, {"iterations": 2, "lam": np.zeros(1)}


def _break_solver(ctrl, t, mode, monkeypatch):
    ws = ctrl._work[t]
    if hasattr(ws, "model"):
        ws.model = _FakeDaqp(ws._ny, mode)
    elif hasattr(ws, "solver") and not isinstance(ws.solver, str):
        n = ws.maps.n_var if hasattr(ws, "maps") else ws.structure.n_y
        ws.solver = _FakeClarabel(n, mode)
    else:  # any qpsolvers solver
        import qpsolvers

        def fake(problem, solver=None, **kw):
            if mode == "raise":
                raise RuntimeError("boom inside the solver")
            sol = qpsolvers.Solution(problem)
            sol.found, sol.x = True, np.full(len(problem.q), np.nan)
            return sol

        monkeypatch.setattr(qpsolvers, "solve_problem", fake)


@pytest.mark.parametrize("backend, solver", BACKENDS)
@pytest.mark.parametrize("mode", ["nan", "raise"])
def test_nan_answers_and_solver_exceptions_become_counted_warned_fallbacks(
        curve, backend, solver, mode, monkeypatch):
    plan, ctg = curve
    ctrl = ACMPC(plan, ctg, MPCConfig(H=3, backend=backend, solver=solver)).setup()
    assert not ctrl.make_step(1, _plan_prefix(plan, 1)).used_fallback
    for t in (2, 3, 4):
        _break_solver(ctrl, t, mode, monkeypatch)
    with pytest.warns(FallbackWarning) as record:
        rs = [ctrl.make_step(t, _plan_prefix(plan, t)) for t in (2, 3, 4)]
    assert all(r.used_fallback and r.fallback_kind == "policy" for r in rs)
    assert all(np.all(np.isfinite(r.x)) for r in rs)
    assert np.allclose(rs[0].x, ctg.policy(2, _plan_prefix(plan, 2)))
    assert ctrl.stats.fallback_count == 3 and ctrl.stats.used_fallback.tolist() == [
        False, True, True, True]
    fallback_warnings = [w for w in record if issubclass(w.category, FallbackWarning)]
    assert len(fallback_warnings) == 1  # once per controller and kind
    text = str(fallback_warnings[0].message)
    assert "t=2" in text
    assert ("non-finite" in text) if mode == "nan" else ("RuntimeError" in text)
    assert fallback_warnings[0].message.kind == "policy"


def test_forced_solver_failure_uses_the_counted_policy_fallback(curve):
    plan, ctg = curve
    for backend in ("cvxpy", "clarabel"):
        ctrl = ACMPC(plan, ctg, MPCConfig(H=3, backend=backend,
                                          solver_options={"max_iter": 1}))
        prefix = _plan_prefix(plan, 2)
        with pytest.warns(FallbackWarning, match="MaxIterations"):
            r = ctrl.make_step(2, prefix)
        assert r.used_fallback and "fallback" in r.status
        assert np.allclose(r.x, ctg.policy(2, prefix))
        ctrl.make_step(3, np.vstack([prefix[1:], r.x[None]]))  # counted, not warned again
        assert ctrl.stats.fallback_count == 2
        assert ctrl.stats.used_fallback.tolist() == [True, True]


@pytest.mark.parametrize("backend", ["clarabel", "cvxpy"])
def test_later_sqp_failure_keeps_the_last_good_iterate(curve, backend, monkeypatch):
    plan, ctg = curve
    problem = plan.problem
    prefix = problem.prefix + np.array([[0.0, 0.05], [0.03, 0.08]])
    cfg = dict(H=problem.T, linearization="previous", backend=backend, tolerance=1e-11)
    one = ACMPC(plan, ctg, MPCConfig(sqp_iterations=1, **cfg)).make_step(0, prefix)
    two = ACMPC(plan, ctg, MPCConfig(sqp_iterations=2, **cfg)).make_step(0, prefix)
    ctrl = ACMPC(plan, ctg, MPCConfig(sqp_iterations=5, **cfg)).setup()
    ws = ctrl._work[0]
    real, calls = ws.solve_full, []

    def third_fails(*a):
        calls.append(1)
        raw = real(*a)
        if len(calls) == 3:
            raw.success, raw.y, raw.status = False, None, "scripted failure"
        return raw

    monkeypatch.setattr(ws, "solve_full", third_fails)
    with pytest.warns(FallbackWarning, match="last good iterate"):
        r = ctrl.make_step(0, prefix)
    assert r.fallback_kind == "sqp" and r.sqp_iterations == 3 and r.used_fallback
    assert np.array_equal(r.prediction, two.prediction)  # iterate 2, not thrown away
    assert not np.allclose(r.prediction, one.prediction, atol=1e-9)
    assert ctrl.stats.fallback_count == 1


# ---------------------------------------------------------------------- back-ends agree
@pytest.mark.parametrize("t, H", [(0, 4), (3, 4), (9, 4), (2, 12)])
def test_backends_agree_on_the_same_step(curve, t, H):
    plan, ctg = curve
    prefix = _plan_prefix(plan, t) + np.array([0.02, -0.03])
    answers = {}
    for backend, solver in [("cvxpy", "clarabel"), ("clarabel", "clarabel"),
                            ("qpsolvers", "clarabel"), ("qpsolvers", "daqp"),
                            ("qpsolvers", "piqp"), ("qpsolvers", "proxqp")]:
        opts = {"primal_tol": 1e-12} if solver == "daqp" else {}
        ctrl = ACMPC(plan, ctg, MPCConfig(H=H, backend=backend, solver=solver, rho=0.5,
                                          tolerance=1e-10, solver_options=opts))
        r = ctrl.make_step(t, prefix)
        assert not r.used_fallback, (backend, solver, r.status)
        answers[(backend, solver)] = r
    ref = answers[("clarabel", "clarabel")]
    for key, r in answers.items():
        assert np.max(np.abs(r.prediction - ref.prediction)) < 1e-6, key
        assert abs(r.objective - ref.objective) < 1e-6 * max(1.0, abs(ref.objective)), key


def test_step_qp_objective_is_stage_costs_plus_cost_to_go_plus_tube(lq):
    """On an LQ problem the model objective is exact: compare with an independent sum."""
    plan, ctg = lq
    problem, k, H, rho, t = plan.problem, plan.problem.k, 3, 0.7, 2
    ctrl = ACMPC(plan, ctg, MPCConfig(H=H, rho=rho))
    rng = np.random.default_rng(1)
    prefix = rng.normal(size=(k, problem.n))
    qp = ctrl.step_qp(t, prefix)
    xs = rng.normal(size=(H, problem.n))
    y = np.concatenate([xs.ravel(), np.zeros(qp.n_slack)])
    # independent: full trajectory with x_{t-k:t-1} = prefix, x_{t:t+H-1} = xs
    ext = problem.extended(plan.x).copy()
    ext[t:t + k] = prefix
    ext[t + k:t + k + H] = xs
    stage = 0.0
    for s in range(t, t + H):
        r = problem.stage(s, ext[s:s + k + 1]).r
        stage += float(r @ r)
    z = ext[t + H:t + H + k]
    tube = rho * float(np.sum((plan.x[t + H - 1] - xs[-1]) ** 2))
    expected = stage + ctg.value(t + H, z) + tube
    assert abs(qp.objective(y) - expected) < 1e-9 * max(1.0, abs(expected))


# ---------------------------------------------------------------------- exactness
def test_full_replanning_from_the_plan_prefix_reproduces_the_plan(curve):
    plan, ctg = curve
    T = plan.problem.T
    for backend in ("cvxpy", "clarabel"):
        ctrl = ACMPC(plan, ctg, MPCConfig(H=T, backend=backend, tolerance=1e-10))
        r = ctrl.make_step(0, plan.problem.prefix)
        assert r.shrinking and r.prediction.shape == plan.x.shape
        assert np.max(np.abs(r.prediction - plan.x)) < 1e-6


def test_sqp_iterations_converge_to_the_offline_solution(curve):
    """H = T from a perturbed prefix: SQP steps vs the offline SQP solver on that problem."""
    plan, ctg = curve
    problem = plan.problem
    prefix = problem.prefix + np.array([[0.0, 0.05], [0.03, 0.08]])
    reference = solve(problem.with_terms(problem.terms, prefix=prefix), "sqp", x0=plan.x)
    ctrl = ACMPC(plan, ctg, MPCConfig(H=problem.T, linearization="previous",
                                      sqp_iterations=30, sqp_tolerance=1e-11,
                                      backend="clarabel", tolerance=1e-11))
    r = ctrl.make_step(0, prefix)
    assert 1 < r.sqp_iterations < 30
    assert np.max(np.abs(r.prediction - reference.x)) < 1e-6
    one = ACMPC(plan, ctg, MPCConfig(H=problem.T, backend="clarabel")).make_step(0, prefix)
    assert np.max(np.abs(one.prediction - reference.x)) > 10 * np.max(
        np.abs(r.prediction - reference.x))  # the extra iterations matter


def test_exact_cost_to_go_makes_every_horizon_optimal_on_lq(lq):
    """Bellman: with the exact cost-to-go, one step of any H gives the plan's x_t."""
    plan, ctg = lq
    problem = plan.problem
    for H in (1, 2, 4, problem.T):
        for backend in ("clarabel", "cvxpy"):
            ctrl = ACMPC(plan, ctg, MPCConfig(H=H, backend=backend, rho=0.0,
                                              tolerance=1e-11))
            for t in (0, 3, problem.T - 2):
                r = ctrl.make_step(t, _plan_prefix(plan, t))
                L = r.prediction.shape[0]
                assert np.max(np.abs(r.prediction - plan.x[t:t + L])) < 1e-9, (H, t)


# ---------------------------------------------------------------------- robustness
def test_penetrating_prefix_still_gets_an_answer(curve):
    plan, ctg = curve
    t = 5
    prefix = _plan_prefix(plan, t).copy()
    prefix[-1, 1] -= 0.3  # x_{t-1} well below the curve
    assert plan.problem.term("above_curve").feature.value(prefix[None, -1:])[0, 0] > 0.2
    for backend in ("cvxpy", "clarabel", "qpsolvers"):
        ctrl = ACMPC(plan, ctg, MPCConfig(H=1, backend=backend, solver="piqp"))
        r = ctrl.make_step(t, prefix)
        assert not r.used_fallback and np.all(np.isfinite(r.x)), backend


def test_unreachable_final_equalities_activate_the_slack(curve):
    """At t = T-1 the final velocity equality fixes x_{T-1} = x_{T-2}: off-target prefix."""
    plan, ctg = curve
    T = plan.problem.T
    prefix = _plan_prefix(plan, T - 1) + np.array([[0.0, 0.0], [0.1, 0.0]])
    for backend in ("cvxpy", "clarabel", "qpsolvers"):
        r = ACMPC(plan, ctg, MPCConfig(H=1, backend=backend, solver="daqp")).make_step(
            T - 1, prefix)
        assert not r.used_fallback and r.shrinking
        # L1 penalty: the total violation |x - target| + |x - x_{T-2}| >= 0.1 is split
        assert r.slack_max > 0.01, backend
        assert plan.x[-1, 0] - 1e-6 <= r.x[0] <= prefix[-1, 0] + 1e-6


def test_slack_is_active_when_the_linearized_constraint_cannot_hold(curve):
    """Prefix far inside the forbidden region with H = 1 and a huge tube pulling down."""
    plan, ctg = curve
    t = 4
    prefix = _plan_prefix(plan, t).copy()
    prefix[:, 1] -= 1.0
    ctrl = ACMPC(plan, ctg, MPCConfig(H=1, backend="clarabel", slack_weight=1e-2))
    r = ctrl.make_step(t, prefix)
    assert not r.used_fallback
    assert r.slack_max > 1e-3  # a cheap slack lets the constraint give


def test_stats_record_every_step(curve):
    plan, ctg = curve
    ctrl = ACMPC(plan, ctg, MPCConfig(H=3, backend="clarabel"))
    for t in range(4):
        ctrl.make_step(t, _plan_prefix(plan, t))
    st = ctrl.stats
    assert st.t.tolist() == [0, 1, 2, 3] and st.fallback_count == 0
    assert np.all(st.iterations > 0) and np.all(st.solve_time_s > 0)
    assert np.all(st.step_time_s >= st.solve_time_s)
    assert st.summary()["steps"] == 4


# ---------------------------------------------------------------------- errors
@pytest.mark.parametrize("kwargs, words", [
    ({"H": 0}, "H must be an integer >= 1"),
    ({"H": 2, "rho": -1.0}, "rho must be >= 0"),
    ({"H": 2, "backend": "matlab"}, "unknown backend"),
    ({"H": 2, "linearization": "random"}, "unknown linearization"),
    ({"H": 2, "sqp_iterations": 0}, "sqp_iterations"),
    ({"H": 2, "backend": "qpsolvers", "solver": "nosuchsolver"}, "not installed"),
    ({"H": 2, "rho": float("inf")}, "rho must be finite"),
    ({"H": 2, "rho": float("nan")}, "rho must be >= 0"),
    ({"H": 2, "slack_weight": float("inf")}, "slack_weight must be positive and finite"),
    ({"H": 2, "tolerance": float("inf")}, "tolerance must be positive and finite"),
    ({"H": 2, "solver_options": {"max_iterations": 5}}, r"unknown clarabel option.*max_iter"),
    ({"H": 2, "backend": "qpsolvers", "solver": "daqp", "solver_options": {"eps": 1}},
     r"unknown daqp option.*primal_tol"),
])
def test_config_errors(kwargs, words):
    with pytest.raises(ProblemDefinitionError, match=words):
        MPCConfig(**kwargs)


def test_controller_errors(curve):
    plan, ctg = curve
    T = plan.problem.T
    with pytest.raises(ProblemDefinitionError, match="longer than the task"):
        ACMPC(plan, ctg, MPCConfig(H=T + 1))
    ctrl = ACMPC(plan, ctg, H=2)
    with pytest.raises(ProblemDefinitionError, match="prefix has shape"):
        ctrl.make_step(0, np.zeros((3, 2)))
    for bad in ([np.nan, 0.0], [0.0, np.inf], [np.inf, -np.inf]):
        with pytest.raises(ProblemDefinitionError, match="NaN") as exc:
            ctrl.make_step(1, np.array([[0.0, 0.0], bad]))
        assert exc.value.term == "prefix" and exc.value.time_step == 1
    with pytest.raises(ProblemDefinitionError, match="integer in"):
        ctrl.make_step(T, plan.problem.prefix)
    other = build_cost_to_go(curve_problem(T=6), solve(curve_problem(T=6), "al",
                                                       x0=curve_guess(6)))
    with pytest.raises(ProblemDefinitionError, match="does not belong"):
        ACMPC(plan, other, H=2)


def test_config_is_a_cvxpy_free_teaching_object():
    cfg = MPCConfig(H=3)
    assert cfg.backend == "cvxpy" and cfg.linearization == "plan"
    assert isinstance(cp.CLARABEL, str)


@pytest.mark.parametrize("term, error, words", [
    (lambda x: cp.sum_squares(x[:, 5]), ProblemDefinitionError, r"shape \(4, 2\).*x\[:, 1\]"),
    (lambda x: np.nan * cp.sum_squares(x[:, 1]), ProblemDefinitionError, "NaN or inf"),
    (lambda x: cp.sum_squares(x[:, 1] - np.inf), ProblemDefinitionError, "NaN or inf"),
    (lambda x: -cp.sum_squares(x), NonConvexTermError, "concave"),
    # issue 25.6: a raising callback, an absurd scale, a division by zero
    (lambda x: 1 / 0, ProblemDefinitionError, "your extra_cost raised ZeroDivisionError"),
    (lambda x: x.no_such_attribute, ProblemDefinitionError, "raised AttributeError"),
    (lambda x: {}["weight"], ProblemDefinitionError, "raised KeyError"),
    (lambda x: 1e300 * cp.sum_squares(x), ProblemDefinitionError, r"beyond 1e\+10"),
    (lambda x: cp.sum_squares(x) / 0.0, ProblemDefinitionError, "not a finite number"),
])
def test_bad_student_terms_are_explained(curve, term, error, words):
    plan, ctg = curve
    with pytest.raises(error, match=words):
        ACMPC(plan, ctg, MPCConfig(H=4, extra_cost=term)).setup()


def test_no_library_warning_in_a_students_step(curve):
    import warnings

    plan, ctg = curve
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ctrl = ACMPC(plan, ctg, MPCConfig(H=4, extra_cost=lambda x: cp.norm1(x[:, 1])))
        for t in range(plan.problem.T):
            ctrl.make_step(t, _plan_prefix(plan, t))


def test_a_fallback_in_a_step_with_an_extra_cost_names_it(curve, monkeypatch):
    """Issue 25.6: the user's term is the first suspect, and the warning says so."""
    from acmpc_lib.errors import ExtraCostFallbackWarning

    plan, ctg = curve
    ctrl = ACMPC(plan, ctg, MPCConfig(H=3, extra_cost=lambda x: cp.norm1(x[:, 1]))).setup()
    _break_solver(ctrl, 2, "nan", monkeypatch)
    with pytest.warns(ExtraCostFallbackWarning, match="carries your extra_cost") as record:
        r = ctrl.make_step(2, _plan_prefix(plan, 2))
    assert r.used_fallback and issubclass(record[0].category, FallbackWarning)
    plain = ACMPC(plan, ctg, MPCConfig(H=3)).setup()
    _break_solver(plain, 2, "nan", monkeypatch)
    with pytest.warns(FallbackWarning) as record:
        plain.make_step(2, _plan_prefix(plan, 2))
    assert not any(issubclass(w.category, ExtraCostFallbackWarning) for w in record)


@pytest.mark.parametrize("t, prefix, words", [
    ("2", None, r"got '2' \(str\)"), (None, None, r"got None"), (2.0, None, r"\(float\)"),
    (True, None, "got True"), (2, "abc", "array of numbers, got str"),
    (2, [[None, 1.0], [0.0, 0.0]], "NaN or inf"), (2, np.zeros((5, 5)), "shape"),
])
def test_make_step_turns_wrong_types_into_named_errors(curve, t, prefix, words):
    plan, ctg = curve
    ctrl = ACMPC(plan, ctg, MPCConfig(H=3)).setup()
    with pytest.raises(ProblemDefinitionError, match=words):
        ctrl.make_step(t, _plan_prefix(plan, 2) if prefix is None else prefix)


@pytest.mark.parametrize("which, words", [("plan", "plan must be a Plan"),
                                          ("ctg", "cost_to_go must be a CostToGo"),
                                          ("config", "config must be an MPCConfig")])
def test_the_constructor_names_a_wrong_argument_type(curve, which, words):
    plan, ctg = curve
    args = {"plan": plan, "ctg": ctg, "config": MPCConfig(H=3)}
    args[which] = "oops"
    with pytest.raises(ProblemDefinitionError, match=words):
        ACMPC(args["plan"], args["ctg"], args["config"])


@pytest.mark.parametrize("backend", [{"backend": "cvxpy"}, {"backend": "clarabel"},
                                     {"backend": "qpsolvers", "solver": "daqp"}])
@pytest.mark.parametrize("fixture", ["curve", "lq"])
def test_the_prefix_map_equals_the_vectors_evaluated_at_the_prefix(backend, fixture, request):
    """Set-up's affine map ``u(z) = u_0 + U z`` (the folds batched over the k n + 1 points
    it is made from) against the step's vectors evaluated at ``z`` directly, at random
    prefixes, every step, both cost-to-go modes (``curve``: penalised, ``lq``: exact)."""
    plan, ctg = request.getfixturevalue(fixture)
    ctrl = ACMPC(plan, ctg, MPCConfig(H=3, **backend)).setup()
    rng = np.random.default_rng(1)
    for t, sp_ in enumerate(ctrl._steps):
        z = _plan_prefix(plan, t) + 0.1 * rng.standard_normal((ctrl.k, ctrl.n))
        direct = ctrl._work[t].vector(*ctrl._values(sp_, sp_.plan_values, z))
        mapped = ctrl._U[t].dot(z.ravel()) + ctrl._u0[t]
        fin = np.isfinite(direct)
        assert np.array_equal(fin, np.isfinite(mapped))
        scale = max(1.0, float(np.max(np.abs(direct[fin]))))
        assert np.max(np.abs(mapped[fin] - direct[fin])) <= 1e-12 * scale, t
