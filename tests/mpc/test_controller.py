"""Tests of the ACMPC step (acmpc_lib.mpc): DPP, caching, back-end agreement, exactness.

Every expected value is computed by another method (a dense KKT solve, the offline SQP
solver, the cost-to-go's own value function, another QP solver), never copied.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.mpc import ACMPC, MPCConfig, structure_cache_size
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
    problem = ctrl._steps[2].structure.backend_cache["cvxpy"].problem
    assert problem.is_dpp()
    names = {p.name() for p in problem.parameters()}
    assert any(n.startswith("J") and "pull_to_curve" in n for n in names)  # linearized
    assert not any(n.startswith("J") and "acceleration" in n for n in names)  # constant


def test_second_step_does_not_recanonicalise(curve, monkeypatch):
    plan, ctg = curve
    ctrl = ACMPC(plan, ctg, MPCConfig(H=3, backend="cvxpy"))
    ctrl.make_step(1, _plan_prefix(plan, 1))
    step = ctrl._steps[2].structure.backend_cache["cvxpy"]
    param_prog = step.problem._cache.param_prog
    calls = []
    from cvxpy.reductions.dcp2cone import cone_matrix_stuffing as cms

    original = cms.ConeMatrixStuffing.apply

    def spy(self, problem):
        calls.append(1)
        return original(self, problem)

    monkeypatch.setattr(cms.ConeMatrixStuffing, "apply", spy)
    assert ctrl._steps[2].structure is ctrl._steps[1].structure  # same structure key
    prefix = _plan_prefix(plan, 2) + 0.01
    r = ctrl.make_step(2, prefix)
    assert not r.used_fallback
    assert calls == []  # only the parameter values changed
    assert step.problem._cache.param_prog is param_prog


def test_structures_are_shared_between_controllers(curve):
    plan, ctg = curve
    for H in (2, 5):
        ACMPC(plan, ctg, MPCConfig(H=H, backend="clarabel")).setup()
    before = structure_cache_size()
    ctrl = ACMPC(plan, ctg, MPCConfig(H=5, backend="clarabel", rho=3.0)).setup()
    assert structure_cache_size() == before
    # the tail of H = 5 (remaining problems of length 1..5) is the tail of any H >= 5
    other = ACMPC(plan, ctg, MPCConfig(H=7, backend="clarabel")).setup()
    assert other._steps[-1].structure is ctrl._steps[-1].structure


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


def test_forced_solver_failure_uses_the_counted_policy_fallback(curve):
    plan, ctg = curve
    for backend in ("cvxpy", "clarabel"):
        ctrl = ACMPC(plan, ctg, MPCConfig(H=3, backend=backend,
                                          solver_options={"max_iter": 1}))
        prefix = _plan_prefix(plan, 2)
        r = ctrl.make_step(2, prefix)
        assert r.used_fallback and "fallback" in r.status
        assert np.allclose(r.x, ctg.policy(2, prefix))
        ctrl.make_step(3, np.vstack([prefix[1:], r.x[None]]))
        assert ctrl.stats.fallback_count == 2
        assert ctrl.stats.used_fallback.tolist() == [True, True]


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
    with pytest.raises(ProblemDefinitionError, match="NaN"):
        ctrl.make_step(0, np.full((2, 2), np.nan))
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
