"""Chapter 3 exercise checks (3.1 end eigenvalue, 3.2 another start): right, wrong, absurd,
malformed."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.exercises.ch03 import check_end_eigenvalue, check_other_start, end_eigenvalue
from acmpc_lib.mpc.cost_to_go import build_cost_to_go
from acmpc_lib.solvers import solve
from acmpc_lib.tasks.oned import oned_problem

NU = 1e4


def test_end_eigenvalue_correct_in_every_form():
    exact = end_eigenvalue(NU)
    for nu, pred in [(NU, exact), (NU, NU / 2), (np.int64(10000), np.float64(NU / 2)),
                     (10000, np.array(NU / 2 + 2.25))]:
        fb = check_end_eigenvalue(nu, pred)
        assert fb.solved and "nu/2" in fb.message


def test_end_eigenvalue_wrong_answers():
    fb = check_end_eigenvalue(NU, None)                         # the unchanged notebook
    assert not fb.solved and "no prediction" in fb.message
    fb = check_end_eigenvalue(NU, NU)                           # both springs at full strength
    assert not fb.solved and "100 % off" in fb.message and "full strength" in fb.message
    assert "nu/2" not in fb.message                             # the hint does not tell
    fb = check_end_eigenvalue(NU, NU / 4)                       # Hessian convention mixed up
    assert not fb.solved and "factor 2" in fb.message
    fb = check_end_eigenvalue(NU, 524290)                       # the thesis's number copied
    assert not fb.solved and "thesis's value" in fb.message
    fb = check_end_eigenvalue(NU, -3.0)
    assert not fb.solved and "not positive" in fb.message
    fb = check_end_eigenvalue(-1.0, 5.0)
    assert not fb.solved and "out of range" in fb.message
    fb = check_end_eigenvalue(1e15, 5e14)
    assert not fb.solved and "loses its digits" in fb.message


@pytest.mark.parametrize("pred, words", [("5000", "string"), (np.array([5000.0, 1.0]), "array"),
                                         (np.nan, "not a finite")])
def test_end_eigenvalue_malformed(pred, words):
    fb = check_end_eigenvalue(NU, pred)
    assert not fb.solved and words in fb.message and "prediction" in fb.message


@pytest.fixture(scope="module")
def nominal():
    problem = oned_problem(T=20)
    return problem, solve(problem, "sqp")


def test_other_start_correct(nominal):
    problem, plan = nominal
    fb = check_other_start(problem, plan, build_cost_to_go(problem, plan, mode="exact"), H=1)
    assert fb.solved and "Bellman" in fb.message
    stiff = build_cost_to_go(problem, plan, mode="penalised", nu=1e6)
    fb = check_other_start(problem, plan, stiff, H=np.int64(1))
    assert fb.solved and "nu = 1e+06" in fb.message


def test_other_start_wrong_and_absurd(nominal):
    problem, plan = nominal
    default = build_cost_to_go(problem, plan, mode="penalised", nu=1e2)
    fb = check_other_start(problem, plan, default, H=1)         # the unchanged notebook
    assert not fb.solved and "max |x_shoot - x_direct|" in fb.message
    assert "mode='exact'" not in fb.message.split("Hint:")[1]   # the hint does not tell
    fb = check_other_start(problem, plan, default, H=20)        # solved by the horizon
    assert not fb.solved and "keeps H = 1" in fb.message
    fb = check_other_start(problem, plan, default, H=1, start=0.0)   # the nominal start
    assert not fb.solved and "plan's own start" in fb.message
    other = problem.with_terms(problem.terms, prefix=np.full((2, 1), -0.5))
    cheat = build_cost_to_go(other, solve(other, "sqp"), mode="penalised", nu=1e2)
    fb = check_other_start(problem, plan, cheat, H=1)           # cost-to-go of the answer
    assert not fb.solved and "not the cost-to-go of the nominal plan" in fb.message
    fixed = build_cost_to_go(problem, plan, mode="fixed")
    assert not check_other_start(problem, plan, fixed, H=1).solved


@pytest.mark.parametrize("H, words", [("1", "string"), (np.array([1, 2]), "array"),
                                      (np.nan, "not a finite"), (1.5, "whole number")])
def test_other_start_malformed(nominal, H, words):
    problem, plan = nominal
    fb = check_other_start(problem, plan, build_cost_to_go(problem, plan, mode="exact"), H=H)
    assert not fb.solved and words in fb.message
