"""Forward shooting (5.3) with the cost-to-go reproduces the direct LQ solution (thesis 5.1).

Kept apart from the MPC engineer's ``test_shooting.py``: these tests check the cost-to-go
(recursion and exact variant) through the shooting loop.
"""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.mpc import ACMPC, MPCConfig
from acmpc_lib.mpc.cost_to_go import build_cost_to_go
from acmpc_lib.studies.shooting import forward_shoot
from acmpc_lib.tasks.oned import oned_problem
from tests.lq_reference import kkt_plan, random_lq_problem

# the direct Clarabel path with a tight tolerance: exact to ~1e-15 on these small LQ steps
TIGHT = {"backend": "clarabel", "tolerance": 1e-12}


@pytest.fixture(scope="module", params=["oned", "lq_k2", "lq_k3"])
def lq(request):
    problem = (oned_problem(T=20) if request.param == "oned"
               else random_lq_problem(int(request.param[-1]), seed=5))
    return problem, kkt_plan(problem, nu=50.0)


@pytest.mark.parametrize("mode", ["penalised", "exact"])
def test_shooting_with_any_horizon_reproduces_the_direct_solution(lq, mode):
    problem, plan = lq
    ctg = build_cost_to_go(problem, plan, mode=mode)
    for H in sorted({1, 2, 5, problem.T - 1, problem.T}):
        res = forward_shoot(ACMPC(plan, ctg, MPCConfig(H=H, rho=0.0, **TIGHT)))
        assert res.fallbacks == 0
        err = np.max(np.abs(res.x - plan.x))
        assert err < 1e-9, (H, mode, err)
        assert abs(res.cost - plan.cost) < 1e-9 * max(1.0, plan.cost)


def test_exact_cost_to_go_shoots_optimally_from_other_starts():
    """The exact cost-to-go is a true function of the separator: from another start the
    shooting equals the direct solution of that start. The penalised one only approaches it:
    it misses x_{T-2} = target slightly, the last step cannot meet both final equalities and
    the shot trajectory violates them a little (and may then be *cheaper* than the optimum)."""
    problem = oned_problem(T=20)
    plan = kkt_plan(problem, nu=1e2)
    start = np.array([[0.4], [0.5]])
    other = problem.with_terms(problem.terms, prefix=start)
    direct = kkt_plan(other)
    exact = build_cost_to_go(problem, plan, mode="exact")
    res = forward_shoot(ACMPC(plan, exact, MPCConfig(H=1, rho=0.0, **TIGHT)), start)
    assert np.max(np.abs(res.x - direct.x)) < 1e-9
    assert res.max_constraint_violation < 1e-9
    gaps, violations = [], []
    for nu in (1e1, 1e3, 1e5):
        pen = build_cost_to_go(problem, plan, mode="penalised", nu=nu)
        r = forward_shoot(ACMPC(plan, pen, MPCConfig(H=1, rho=0.0, **TIGHT)), start)
        gaps.append(abs(r.cost - direct.cost))
        violations.append(r.max_constraint_violation)
    assert gaps[0] > gaps[1] > gaps[2] and violations[0] > violations[1] > violations[2]
