"""Tests of forward shooting (acmpc_lib.studies.shooting): exactness on LQ, bookkeeping, sweep."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.mpc import ACMPC, MPCConfig
from acmpc_lib.mpc.cost_to_go import build_cost_to_go
from acmpc_lib.solvers import solve
from acmpc_lib.studies.shooting import forward_shoot, shooting_sweep
from tests.lq_reference import kkt_plan, random_lq_problem
from tests.mpc_toy import curve_guess, curve_problem


@pytest.fixture(scope="module")
def lq():
    problem = random_lq_problem(2, T=9, seed=5)
    plan = kkt_plan(problem)
    return plan, build_cost_to_go(problem, plan, mode="exact")


@pytest.mark.parametrize("H", [1, 2, 3, 5, 9])
def test_shooting_with_the_exact_cost_to_go_reproduces_the_direct_solution(lq, H):
    plan, ctg = lq
    res = forward_shoot(ACMPC(plan, ctg, MPCConfig(H=H, backend="clarabel", rho=0.0)))
    assert np.max(np.abs(res.x - plan.x)) < 1e-9
    assert abs(res.cost - plan.cost) < 1e-9 * max(1.0, plan.cost)
    assert res.max_constraint_violation < 1e-9 and res.fallbacks == 0


def test_shooting_from_another_prefix_matches_the_direct_solve_of_that_problem(lq):
    """The cost-to-go is exact for any separator, so a new start is solved exactly too."""
    plan, ctg = lq
    problem = plan.problem
    prefix = problem.prefix + 0.3
    direct = kkt_plan(problem.with_terms(problem.terms, prefix=prefix))
    res = forward_shoot(lambda: ACMPC(plan, ctg, H=3, rho=0.0, backend="cvxpy"), prefix)
    assert np.max(np.abs(res.x - direct.x)) < 1e-8
    assert abs(res.cost - direct.cost) < 1e-8 * max(1.0, direct.cost)


def test_prefix_of_each_step_is_the_previous_outputs(lq):
    plan, ctg = lq
    ctrl = ACMPC(plan, ctg, H=2, rho=0.0, backend="clarabel")
    seen = []
    original = ctrl.make_step

    def spy(t, prefix):
        seen.append(np.array(prefix))
        return original(t, prefix)

    ctrl.make_step = spy
    res = forward_shoot(ctrl)
    ext = np.vstack([plan.problem.prefix, res.x])
    for t, p in enumerate(seen):
        assert np.array_equal(p, ext[t:t + plan.problem.k])
    assert len(res.stats.t) == plan.problem.T  # stats restarted for this run


def test_sweep_on_a_nonlinear_problem():
    problem = curve_problem()
    plan = solve(problem, "al", x0=curve_guess())
    ctg = build_cost_to_go(problem, plan, mode="penalised")
    sweep = shooting_sweep(plan, ctg, [1, 3, problem.T], rho=0.0)
    assert sweep.cost.shape == (3,) and np.all(sweep.fallbacks == 0)
    # full replanning from the plan's own start reproduces the plan
    assert np.max(np.abs(sweep.results[-1].x - plan.x)) < 1e-6
    # the shot trajectories stay feasible up to the QP tolerance (linearized table)
    assert np.all(sweep.max_constraint_violation < 1e-3)
    # a shot trajectory is feasible for the plan's problem, so it cannot beat the optimum
    # by more than its violation allows
    assert np.all(sweep.cost > plan.cost - 1e-3)
    assert sweep.as_dict()["H"] == [1, 3, problem.T]


def test_shooting_errors(lq):
    plan, ctg = lq
    with pytest.raises(ProblemDefinitionError, match="ACMPC controller"):
        forward_shoot(object())
    with pytest.raises(ProblemDefinitionError, match="initial prefix"):
        forward_shoot(ACMPC(plan, ctg, H=2), np.zeros((5, 5)))
    with pytest.raises(ProblemDefinitionError, match="no horizons"):
        shooting_sweep(plan, ctg, [])
