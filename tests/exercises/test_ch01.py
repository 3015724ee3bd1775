"""Chapter 1 exercise checks: a correct and a typical wrong answer each."""

from __future__ import annotations

from acmpc_lib.exercises.ch01 import check_jerk_penalty, check_velocity_penalty
from acmpc_lib.komo import Difference, cost, velocity
from acmpc_lib.solvers import solve
from acmpc_lib.tasks.oned import oned_problem


def test_jerk_penalty():
    assert check_jerk_penalty(oned_problem(T=30, k=3)).solved
    assert not check_jerk_penalty(oned_problem(T=30, k=2)).solved  # the default notebook
    # adding a jerk term on top of the acceleration is not a swap
    p = oned_problem(T=30, k=3)
    both = p.add(cost("acc_too", Difference(2, 1), range(30)))
    fb = check_jerk_penalty(both)
    assert not fb.solved and "still" in fb.message


def test_velocity_penalty():
    T = 30
    base = oned_problem(T=T)
    plan = solve(base, "sqp")
    assert not check_velocity_penalty(base, plan).solved  # the default notebook
    edited = base.add(cost("velocity_penalty", velocity(1), range(T), weight=0.01))
    assert check_velocity_penalty(edited, solve(edited, "sqp")).solved
    # a typical mistake: the term added but the old plan kept
    assert not check_velocity_penalty(edited, plan).solved
    partial = base.add(cost("velocity_penalty", velocity(1), [0, 1], weight=0.01))
    assert not check_velocity_penalty(partial, solve(partial, "sqp")).solved
