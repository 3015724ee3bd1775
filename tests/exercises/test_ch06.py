"""Exercise checks of chapter 6 fed a correct and a typical wrong answer."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.exercises.ch06 import (
    PERTURBED_START,
    REL_TOL,
    TUBE_HORIZON,
    check_smallest_horizon,
    check_tube_term,
)
from acmpc_lib.studies.shooting_task import shoot_task
from acmpc_lib.tasks.sliding import TaskConfig, generate_trajectory


@pytest.fixture(scope="module")
def plan_result():
    return generate_trajectory(TaskConfig(xi=0.025))


@pytest.fixture(scope="module")
def direct():
    return generate_trajectory(TaskConfig(xi=0.025, start=PERTURBED_START))


def test_tube_term_default_rho_is_not_yet_solved(plan_result, direct):
    curve = shoot_task(plan_result, [TUBE_HORIZON], rho=1.0, start=PERTURBED_START,
                       direct=direct)
    fb = check_tube_term(curve)
    assert not fb.solved and "more than the direct optimum" in fb.message


def test_tube_term_dropped_solves_it(plan_result, direct):
    curve = shoot_task(plan_result, [TUBE_HORIZON], rho=0.0, start=PERTURBED_START,
                       direct=direct)
    assert abs(curve.relative_excess[0]) <= REL_TOL   # the claim the check relies on
    fb = check_tube_term(curve)
    assert fb.solved and "within" in fb.message


def test_tube_term_from_the_nominal_start_is_not_accepted(plan_result):
    fb = check_tube_term(shoot_task(plan_result, [TUBE_HORIZON], rho=0.0))
    assert not fb.solved and "perturbed start" in fb.message


def test_smallest_horizon_right_too_short_and_too_long(plan_result, direct):
    sweep = shoot_task(plan_result, range(1, 16), rho=1.0, start=PERTURBED_START,
                       direct=direct)
    best = sweep.smallest_horizon_within(REL_TOL)
    assert best is not None and best > 1   # H = 1 is not good enough with the tube on
    fb = check_smallest_horizon(best, plan_result, direct=direct)
    assert fb.solved and "smallest horizon within 1 %" in fb.message
    short = check_smallest_horizon(best - 1, plan_result, direct=direct)
    assert not short.solved and "more than" in short.message
    long = check_smallest_horizon(best + 1, plan_result, direct=direct)
    assert not long.solved and "shorter horizon" in long.message


def test_smallest_horizon_rejects_a_non_horizon(plan_result):
    fb = check_smallest_horizon(0, plan_result)
    assert not fb.solved and "out of range" in fb.message
    fb = check_smallest_horizon(2.5, plan_result)
    assert not fb.solved and "whole number" in fb.message
    for bad, words in [("5", "string"), (np.array([3, 4]), "array"), (np.nan, "not a finite"),
                       (60, "out of range")]:
        fb = check_smallest_horizon(bad, plan_result)
        assert not fb.solved and words in fb.message and "H_choice" in fb.message
    fb = check_smallest_horizon(1, plan_result, rho=0.0)     # the tube switched off
    assert not fb.solved and "keeps the tube weight" in fb.message


@pytest.mark.parametrize("bad, words", [("curve", "string"), (np.zeros(2), "array"),
                                        (np.nan, "nan")])
def test_tube_term_malformed(bad, words):
    fb = check_tube_term(bad)
    assert not fb.solved and words in fb.message and "ShootingCurve" in fb.message


def test_tube_term_without_the_exercise_horizon(plan_result, direct):
    curve = shoot_task(plan_result, [3], rho=0.0, start=PERTURBED_START, direct=direct)
    fb = check_tube_term(curve)
    assert not fb.solved and "no run with H = 2" in fb.message
