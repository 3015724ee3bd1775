"""Chapter 1 exercise checks: the correct answer, wrong and absurd ones, malformed input."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.exercises.ch01 import check_jerk_penalty, check_velocity_penalty
from acmpc_lib.komo import Difference, KOMOProblem, cost, velocity
from acmpc_lib.solvers import solve
from acmpc_lib.tasks.oned import oned_problem

T = 30


def test_jerk_penalty_correct():
    fb = check_jerk_penalty(oned_problem(T=T, k=3))
    assert fb.solved and "half-bandwidth 3" in fb.message


def test_jerk_penalty_wrong_answers():
    fb = check_jerk_penalty(oned_problem(T=T, k=2))          # the unchanged notebook
    assert not fb.solved and "penalises no jerk" in fb.message and "k = 2" in fb.message
    both = oned_problem(T=T, k=3).add(cost("acc_too", Difference(2, 1), range(T)))
    fb = check_jerk_penalty(both)                              # added, not swapped
    assert not fb.solved and "still there" in fb.message
    # switching the task off: no final constraints
    p = oned_problem(T=T, k=3)
    bare = KOMOProblem(T, p.prefix, [p.terms[0]])
    fb = check_jerk_penalty(bare)
    assert not fb.solved and "final_position" in fb.message and "switched off" in fb.message
    # a moved target
    fb = check_jerk_penalty(oned_problem(T=T, k=3, target=0.0))
    assert not fb.solved and "target was moved" in fb.message


@pytest.mark.parametrize("bad, words", [("oned_problem(T, k=3)", "string"),
                                        (np.zeros(3), "array"), (np.nan, "nan")])
def test_jerk_penalty_malformed(bad, words):
    fb = check_jerk_penalty(bad)
    assert not fb.solved and words in fb.message and "KOMOProblem" in fb.message


@pytest.fixture(scope="module")
def base():
    return oned_problem(T=T)


def _with_velocity(base, weight=0.01, times=range(T), target=None):
    return base.add(cost("velocity_penalty", velocity(1), times, weight=weight, target=target))


def test_velocity_penalty_correct(base):
    edited = _with_velocity(base)
    fb = check_velocity_penalty(edited, solve(edited, "sqp"))
    assert fb.solved and "drops from" in fb.message


def test_velocity_penalty_wrong_answers(base):
    plan = solve(base, "sqp")
    fb = check_velocity_penalty(base, plan)                    # the unchanged notebook
    assert not fb.solved and "no velocity" in fb.message
    edited = _with_velocity(base)
    fb = check_velocity_penalty(edited, plan)                  # the old plan kept
    assert not fb.solved and "does not belong" in fb.message
    partial = _with_velocity(base, times=[0, 1])
    fb = check_velocity_penalty(partial, solve(partial, "sqp"))
    assert not fb.solved and "2 of 30 steps" in fb.message
    huge = _with_velocity(base, weight=1e3)                    # absurd: velocity decides alone
    fb = check_velocity_penalty(huge, solve(huge, "sqp"))
    assert not fb.solved and "decides alone" in fb.message
    tiny = _with_velocity(base, weight=1e-14)                  # no visible effect
    fb = check_velocity_penalty(tiny, solve(tiny, "sqp"))
    assert not fb.solved and "too small to matter" in fb.message
    zero = _with_velocity(base, weight=0.0)
    fb = check_velocity_penalty(zero, solve(zero, "sqp"))
    assert not fb.solved and "switches it off" in fb.message
    # "solved" by switching the task off: velocities drop to zero without the final constraints
    off = KOMOProblem(T, base.prefix, [base.terms[0], _with_velocity(base).terms[-1]])
    fb = check_velocity_penalty(off, solve(off, "sqp"))
    assert not fb.solved and "switched off" in fb.message


@pytest.mark.parametrize("bad, words", [("plan", "string"), (np.zeros(2), "array"),
                                        (None, "None")])
def test_velocity_penalty_malformed(base, bad, words):
    fb = check_velocity_penalty(_with_velocity(base), bad)
    assert not fb.solved and words in fb.message and "Plan" in fb.message
