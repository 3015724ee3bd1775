"""Chapter 2 exercise checks (2.1 jerk cost-to-go, 2.2 definite E_t): right, wrong, absurd,
malformed."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.exercises.ch02 import check_definite_E, check_jerk_cost_to_go
from acmpc_lib.komo import Difference, KOMOProblem, acceleration, cost, equality, position, velocity
from acmpc_lib.mpc.cost_to_go import build_cost_to_go
from acmpc_lib.solvers import solve
from acmpc_lib.tasks.oned import oned_problem

T = 20


def _ctg(k: int, mode: str = "penalised", problem=None):
    problem = oned_problem(T=T, k=k) if problem is None else problem
    return problem, build_cost_to_go(problem, solve(problem, "sqp"), mode=mode, nu=1e3)


def test_jerk_check_correct():
    for mode in ("penalised", "exact"):
        fb = check_jerk_cost_to_go(*_ctg(3, mode))
        assert fb.solved and "3x3" in fb.message


def test_jerk_check_wrong_and_absurd():
    fb = check_jerk_cost_to_go(*_ctg(2))                        # the unchanged notebook
    assert not fb.solved and "k=2" in fb.message and "2x2" in fb.message
    p3, _ = _ctg(3)
    _, c2 = _ctg(2)
    fb = check_jerk_cost_to_go(p3, c2)                          # stale cost-to-go
    assert not fb.solved and "rebuild" in fb.message
    fb = check_jerk_cost_to_go(*_ctg(3, "fixed"))               # degenerate: V_t = 0
    assert not fb.solved and "plane" in fb.message
    both = oned_problem(T=T, k=3).add(cost("acc", Difference(2, 1), range(T)))
    fb = check_jerk_cost_to_go(*_ctg(3, problem=both))
    assert not fb.solved and "still there" in fb.message
    moved = oned_problem(T=T, k=3, start=1.0)                   # task switched off
    fb = check_jerk_cost_to_go(*_ctg(3, problem=moved))
    assert not fb.solved and "prefix" in fb.message


@pytest.mark.parametrize("bad, words", [("k=3", "string"), (np.eye(3), "array"),
                                        (float("nan"), "nan")])
def test_jerk_check_malformed(bad, words):
    p3, c3 = _ctg(3)
    fb = check_jerk_cost_to_go(p3, bad)
    assert not fb.solved and words in fb.message and "CostToGo" in fb.message


def _no_last_cost(times, final=True) -> KOMOProblem:
    terms = [cost("acceleration", acceleration(1), times)]
    if final:
        terms += [equality("final_position", position(1), T - 1, target=np.array([1.0])),
                  equality("final_velocity", velocity(1), T - 1)]
    return KOMOProblem(T, np.zeros((2, 1)), terms)


def test_definiteness_correct():
    fb = check_definite_E(_no_last_cost(range(T - 1)), mode="penalised", nu=1e3)
    assert fb.solved and "penalty nu" in fb.message
    fb = check_definite_E(_no_last_cost(range(T)), mode="fixed")
    assert fb.solved and "stage cost" in fb.message
    fb = check_definite_E(_no_last_cost(range(T - 1)), mode="Penalised", nu=np.float64(2 ** 20))
    assert fb.solved


def test_definiteness_wrong_and_absurd():
    fb = check_definite_E(_no_last_cost(range(T - 1)), mode="fixed")   # the default
    assert not fb.solved and f"t={T - 1}" in fb.message and "singular" in fb.message
    fb = check_definite_E(_no_last_cost(range(T - 1)), mode="exact")
    assert not fb.solved and "still singular" in fb.message
    fb = check_definite_E(_no_last_cost(range(T - 1)), mode="penalised", nu=1e-8)
    assert not fb.solved and "weaker than" in fb.message
    fb = check_definite_E(_no_last_cost(range(T - 1)), mode="penalised", nu=1e12)
    assert not fb.solved and "badly scaled" in fb.message
    fb = check_definite_E(_no_last_cost(range(T - 1)), mode="penalised", nu=0.0)
    assert not fb.solved and "must be > 0" in fb.message
    fb = check_definite_E(_no_last_cost(range(T - 1)), mode="penalised", nu=None)
    assert not fb.solved and "needs a penalty" in fb.message
    # "solved" by switching the task off: no final constraints, cost on every step
    fb = check_definite_E(_no_last_cost(range(T), final=False), mode="fixed")
    assert not fb.solved and "switched off" in fb.message


@pytest.mark.parametrize("mode, nu, words", [("penalised", "1e3", "string"),
                                              ("penalised", np.array([1e3, 1.0]), "array"),
                                              ("penalised", float("nan"), "not a finite"),
                                              ("augmented", 1e3, "not one of")])
def test_definiteness_malformed(mode, nu, words):
    fb = check_definite_E(_no_last_cost(range(T - 1)), mode=mode, nu=nu)
    assert not fb.solved and words in fb.message
