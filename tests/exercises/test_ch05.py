"""Exercise checks of chapter 5 fed a correct and a typical wrong answer."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from acmpc_lib.exercises.ch05 import check_forced_contact, check_sliding_phase
from acmpc_lib.komo import equality
from acmpc_lib.solvers import solve
from acmpc_lib.tasks.sliding import (
    TaskConfig,
    generate_trajectory,
    table_distance_feature,
    table_task,
)

WINDOW = range(15, 41)


@pytest.fixture(scope="module")
def reference():
    return generate_trajectory(TaskConfig(xi=0.0))


def test_sliding_phase_default_xi_is_not_yet_solved():
    fb = check_sliding_phase(generate_trajectory(TaskConfig(xi=0.025)))
    assert not fb.solved and "less than 0.30 s" in fb.message


def test_sliding_phase_larger_xi_solves_it():
    fb = check_sliding_phase(generate_trajectory(TaskConfig(xi=0.1)))
    assert fb.solved and "xi = 0.1 gives a sliding phase" in fb.message


def _contact(config):
    return equality("table_contact", table_distance_feature(config.arm, config.table_height),
                    WINDOW)


def test_forced_contact_unedited_problem_is_not_yet_solved(reference):
    fb = check_forced_contact(reference.plan, reference.config, WINDOW)
    assert not fb.solved and "off the table" in fb.message


def test_forced_contact_duplicate_constraint_is_not_yet_solved(reference):
    c = reference.config
    plan = solve(table_task(c).add(_contact(c)), method="al", x0=reference.plan.x)
    fb = check_forced_contact(plan, c, WINDOW)
    assert not fb.solved and "not unique" in fb.message


def test_forced_contact_equality_replacing_inequality_is_solved(reference):
    c = reference.config
    keep = [s for s in range(c.T) if s not in WINDOW]
    plan = solve(table_task(c, table_times=keep).add(_contact(c)), method="al",
                 x0=reference.plan.x)
    fb = check_forced_contact(plan, c, WINDOW)
    assert fb.solved, fb.message
    assert plan.cost > reference.plan.cost  # forcing contact can only cost more


def test_sliding_phase_absurd_xi_is_rejected():
    # one a thousand times the useful bound, solved for real; and the absurd answer
    # (xi = 1e6, cost 4.5e4): the check decides on the xi of the result's task before it
    # looks at the plan, so that plan's 4 s multistart would test nothing more
    absurd = generate_trajectory(TaskConfig(xi=1e3))
    assert not absurd.plan.kkt.max > 1e-6  # a converged plan, rejected for its xi alone
    fb = check_sliding_phase(absurd)
    assert not fb.solved and "far beyond the useful range" in fb.message
    larger = dataclasses.replace(absurd, config=dataclasses.replace(absurd.config, xi=1e6))
    fb = check_sliding_phase(larger)
    assert not fb.solved and "xi = 1e+06 is far beyond the useful range" in fb.message


def test_sliding_phase_changed_task_is_rejected():
    fb = check_sliding_phase(generate_trajectory(TaskConfig(xi=0.1, table_height=-0.6)))
    assert not fb.solved and "table_height" in fb.message


def test_sliding_phase_lowered_target_is_rejected(reference):
    fb = check_sliding_phase(reference, min_time_s=0.1)
    assert not fb.solved and "at least 0.30 s" in fb.message


@pytest.mark.parametrize("bad, words", [("xi=0.1", "string"), (np.zeros(2), "array"),
                                        (np.nan, "nan")])
def test_sliding_phase_malformed(bad, words):
    fb = check_sliding_phase(bad)
    assert not fb.solved and words in fb.message and "TrajectoryResult" in fb.message


def test_forced_contact_wrong_window_and_malformed(reference):
    c = reference.config
    fb = check_forced_contact(reference.plan, c, range(15, 16))
    assert not fb.solved and "s = 15..40" in fb.message
    fb = check_forced_contact(reference.plan, c, [])
    assert not fb.solved and "empty" in fb.message
    fb = check_forced_contact(reference.plan, c, "15..40")
    assert not fb.solved and "string" in fb.message
    fb = check_forced_contact(reference.plan, c, np.array([np.nan]))
    assert not fb.solved and "not a time step" in fb.message
    fb = check_forced_contact("plan", c, WINDOW)
    assert not fb.solved and "Plan" in fb.message


def test_forced_contact_hint_is_not_the_code_line(reference):
    fb = check_forced_contact(reference.plan, reference.config, WINDOW)
    hint = fb.message.split("Hint:")[1]
    assert "equality(" not in hint and "table_distance_feature(" not in hint


def test_sliding_phase_honours_a_raised_target():
    """A teacher may ask for a longer phase: the check then measures against that target."""
    result = generate_trajectory(TaskConfig(xi=0.05))
    assert check_sliding_phase(result).solved
    longer = check_sliding_phase(result, min_time_s=0.45)
    assert not longer.solved and "less than 0.45 s" in longer.message
