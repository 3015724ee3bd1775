"""Exercise checks of chapter 2 (2.1 end eigenvalue, 2.2 another start), right and wrong."""

from __future__ import annotations

from acmpc_lib.exercises.ch02 import check_end_eigenvalue, check_other_start, end_eigenvalue
from acmpc_lib.mpc.cost_to_go import build_cost_to_go
from acmpc_lib.solvers import solve
from acmpc_lib.tasks.oned import oned_problem


def test_end_eigenvalue_check():
    nu = 1e4
    assert not check_end_eigenvalue(nu, None).solved          # the unchanged notebook
    wrong = check_end_eigenvalue(nu, nu)                       # forgot the factor 1/2
    assert not wrong.solved and "nu/2" in wrong.message
    assert check_end_eigenvalue(nu, nu / 2).solved             # the leading-order answer
    assert check_end_eigenvalue(nu, end_eigenvalue(nu)).solved
    assert not check_end_eigenvalue(-1.0, 5.0).solved


def test_other_start_check():
    problem = oned_problem(T=20)
    plan = solve(problem, "sqp")
    default = build_cost_to_go(problem, plan, mode="penalised", nu=1e2)
    fb = check_other_start(problem, plan, default, H=1)
    assert not fb.solved and "exact" in fb.message
    assert check_other_start(problem, plan, build_cost_to_go(problem, plan, mode="exact"),
                             H=1).solved
