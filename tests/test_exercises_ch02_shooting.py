"""Exercise 2.2 (shooting from another start) fed a correct and a typical wrong answer."""

from __future__ import annotations

from acmpc_lib.cost_to_go import build_cost_to_go
from acmpc_lib.exercises.ch02 import check_other_start
from acmpc_lib.oned import oned_problem
from acmpc_lib.solvers import solve


def test_other_start_check():
    problem = oned_problem(T=20)
    plan = solve(problem, "sqp")
    default = build_cost_to_go(problem, plan, mode="penalised", nu=1e2)
    fb = check_other_start(problem, plan, default, H=1)
    assert not fb.solved and "exact" in fb.message
    assert check_other_start(problem, plan, build_cost_to_go(problem, plan, mode="exact"),
                             H=1).solved
