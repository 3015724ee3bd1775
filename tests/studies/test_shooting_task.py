"""shooting_study: true table violation, the plan as fixed point, the lower-bound check."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.studies.shooting_task import (
    check_direct_is_lower_bound,
    shoot_task,
    table_penetration,
)
from acmpc_lib.tasks.sliding import TaskConfig, generate_trajectory


@pytest.fixture(scope="module")
def plan_result():
    return generate_trajectory(TaskConfig(xi=0.025))


def test_table_penetration_is_minus_the_height_from_kinematics(plan_result):
    config = plan_result.config
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, size=(30, 2))
    y = config.arm.forward_kinematics(q)[:, 1]
    assert np.allclose(table_penetration(config, q), config.table_height - y, atol=1e-14)


def test_full_replanning_from_the_plan_reproduces_the_plan(plan_result):
    """The plan is a KKT point of every step QP, so shooting must stay on it."""
    curve = shoot_task(plan_result, [plan_result.config.T])
    run = curve.sweep.results[0]
    assert np.max(np.abs(run.x - plan_result.plan.x)) < 1e-5
    assert curve.relative_excess[0] == pytest.approx(0.0, abs=1e-8)
    assert curve.feasible()[0]


def test_lower_bound_check_holds_and_can_fail(plan_result):
    curve = shoot_task(plan_result, [1, 3, 8])
    check = check_direct_is_lower_bound(curve)
    assert check.holds and check.cost_tol > 0
    # a feasible run cheaper than the optimum must make the check fail ...
    cheap = curve.cost.copy()
    cheap[1] = curve.direct_cost - 10 * check.cost_tol
    fake = dataclasses.replace(curve, cost=cheap)
    bad = check_direct_is_lower_bound(fake)
    assert not bad.holds and list(bad.below) == [3]
    # ... unless that run is infeasible, which is then reported but allowed
    viol = curve.table_violation.copy()
    viol[1] = 1e-3
    allowed = check_direct_is_lower_bound(dataclasses.replace(fake, table_violation=viol))
    assert allowed.holds and list(allowed.below) == [3]


def test_cost_tol_covers_the_first_order_gain_of_a_violation(plan_result):
    """Lowering the table by eps lowers the optimum by ~eps * sum(lambda): the allowance."""
    eps = 1e-4
    lower = generate_trajectory(TaskConfig(xi=0.0, table_height=-0.65 - eps))
    base = generate_trajectory(TaskConfig(xi=0.0))
    gain = base.plan.cost - lower.plan.cost
    assert gain == pytest.approx(eps * np.sum(base.plan.lam), rel=0.05)


def test_bad_arguments_raise_library_errors(plan_result):
    with pytest.raises(ProblemDefinitionError):
        shoot_task(plan_result, [1], cost_to_go="nope")
    with pytest.raises(ProblemDefinitionError):
        shoot_task(plan_result, [1], start=(1.3, -0.26), direct=plan_result)


def test_horizons_beyond_every_projected_cost_to_go_reproduce_the_plan():
    """Step t uses J_{t+H}; when no J_{t+H} is a PSD-projected one, the plan is a KKT point
    of every step QP and must be reproduced; shorter horizons may drift."""
    from acmpc_lib.mpc import ACMPC, MPCConfig
    from acmpc_lib.mpc.cost_to_go import build_cost_to_go

    res = generate_trajectory(TaskConfig(xi=0.1))
    ctg = build_cost_to_go(res.problem, res.plan)
    projected = ACMPC(res.plan, ctg, MPCConfig(H=1)).setup().projected_cost_to_go
    assert projected, "the test needs an indefinite V_t (the table's negative curvature)"
    last = max(projected)
    curve = shoot_task(res, [last, last + 1, last + 5])
    assert np.all(np.abs(curve.relative_excess[1:]) < 1e-7)
    assert np.max(np.abs(curve.sweep.results[1].x - res.plan.x)) < 1e-5
    assert curve.relative_excess[0] > 10 * np.abs(curve.relative_excess[1:]).max()
