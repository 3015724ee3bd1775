"""Exercise checks of chapter 5 fed a correct and a typical wrong answer."""

from __future__ import annotations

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
    assert not fb.solved and "Hint" in fb.message


def test_sliding_phase_larger_xi_solves_it():
    assert check_sliding_phase(generate_trajectory(TaskConfig(xi=0.1))).solved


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
