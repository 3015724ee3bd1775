"""Exercise checks of chapter 3 fed a correct and a typical wrong answer."""

from __future__ import annotations

import numpy as np

from acmpc_lib.exercises.ch03 import check_definite_E, check_jerk_cost_to_go
from acmpc_lib.komo import KOMOProblem, acceleration, cost, equality, position, velocity
from acmpc_lib.mpc.cost_to_go import build_cost_to_go
from acmpc_lib.solvers import solve
from acmpc_lib.tasks.oned import oned_problem


def _ctg(k: int, mode: str = "penalised"):
    problem = oned_problem(T=20, k=k)
    return problem, build_cost_to_go(problem, solve(problem, "sqp"), mode=mode, nu=1e3)


def test_jerk_check():
    assert check_jerk_cost_to_go(*_ctg(3)).solved
    assert check_jerk_cost_to_go(*_ctg(3, "exact")).solved
    wrong = check_jerk_cost_to_go(*_ctg(2))  # the unchanged notebook
    assert not wrong.solved and "k=3" in wrong.message
    p3, _ = _ctg(3)
    _, c2 = _ctg(2)
    assert not check_jerk_cost_to_go(p3, c2).solved  # stale cost-to-go


def _no_last_cost(times) -> KOMOProblem:
    T = 20
    terms = [cost("acceleration", acceleration(1), times),
             equality("final_position", position(1), T - 1, target=np.array([1.0])),
             equality("final_velocity", velocity(1), T - 1)]
    return KOMOProblem(T, np.zeros((2, 1)), terms)


def test_definiteness_check():
    default = check_definite_E(_no_last_cost(range(19)), mode="fixed")
    assert not default.solved and "t=19" in default.message
    assert not check_definite_E(_no_last_cost(range(19)), mode="penalised", nu=0.0).solved
    assert check_definite_E(_no_last_cost(range(19)), mode="penalised", nu=1e3).solved
    assert check_definite_E(_no_last_cost(range(20)), mode="fixed").solved
