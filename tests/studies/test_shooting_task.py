"""shooting_task: true table violation, the plan as fixed point of every step, the lower-bound
check."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.studies.shooting_task import (
    ALL_HORIZONS,
    HORIZON_GRID,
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


XIS = (0.0, 0.01, 0.025, 0.1)
#: the horizons of the grid XIS x {0, 1} that chapter 6 does not shoot. Its cells 4-5 assert
#: the same property on the default back-end (relative excess < 1e-6, no fallback,
#: |x - x*| < 1e-4, feasible) for rho = 0,
#: xi = 0, 0.025, 0.1 and the horizons HORIZON_GRID (all 50 with FULL = True); executing those
#: here as well was the same check twice. Every horizon matters: the projection of an
#: indefinite V_tau shows only at the horizons H = tau - t that end on it.
#: The tube term rho |x*_{t+H-1} - x_{t+H-1}|^2 is zero at the plan, whatever xi: it is checked
#: at every horizon at the two ends of the xi range (no pull, the strongest pull), not at all
#: four (0.01 and 0.025 with rho = 1 repeated the same check at 7 s more).
REST = tuple(H for H in ALL_HORIZONS if H not in HORIZON_GRID)
NOT_IN_CHAPTER_6 = [(0.01, 0.0, ALL_HORIZONS), (0.0, 1.0, ALL_HORIZONS), (0.1, 1.0, ALL_HORIZONS),
                    (0.0, 0.0, REST), (0.025, 0.0, REST), (0.1, 0.0, REST)]


@pytest.fixture(scope="module")
def plans():
    """One direct solution per xi, shared by every (rho, H) of the grid below."""
    return {xi: generate_trajectory(TaskConfig(xi=xi)) for xi in XIS}


@pytest.mark.parametrize("xi,rho,Hs", NOT_IN_CHAPTER_6,
                         ids=[f"{xi}-{rho}-{'all' if len(Hs) == 50 else 'rest'}"
                              for xi, rho, Hs in NOT_IN_CHAPTER_6])
def test_shooting_reproduces_the_direct_optimum_at_every_horizon(plans, xi, rho, Hs):
    """The plan is a fixed point of every step QP, also where V_{t+H} is indefinite and had
    to be projected (re-centred at the plan): shooting with H = 1 .. 50 reproduces the
    direct optimum. A property of the step QPs, checked with the active-set solver DAQP
    (exact up to round-off, 2.5 times as fast here), so to the plan's own precision: 1e-8
    in relative cost and 1e-6 rad (the plan's KKT residual is 1e-8). Chapter 6 shoots the
    grid's horizons on the default interior-point back-end (to 1e-6 and 1e-4 rad there)."""
    from acmpc_lib.mpc.cost_to_go import build_cost_to_go

    res = plans[xi]
    ctg = build_cost_to_go(res.problem, res.plan)
    assert any(ctg.eigvals(t)[0] < 0 for t in range(ctg.T)), "needs a projected V_t"
    curve = shoot_task(res, Hs, rho=rho, backend="qpsolvers", solver="daqp")
    assert list(curve.Hs) == list(Hs)
    assert np.max(np.abs(curve.relative_excess)) < 1e-8, curve.relative_excess
    dx = [np.max(np.abs(r.x - res.plan.x)) for r in curve.sweep.results]
    assert max(dx) < 1e-6, dx
    assert np.all(curve.feasible()) and not np.any(curve.fallbacks)


@pytest.mark.parametrize("rho", [0.0, 1.0])
def test_active_set_step_reproduces_the_plan_to_its_own_precision(plans, rho):
    """With an active-set QP solver (exact up to round-off) the plan is reproduced to the
    precision of the plan itself, for every horizon whose terminal cost was projected."""
    from acmpc_lib.mpc.cost_to_go import build_cost_to_go

    res = plans[0.0]
    ctg = build_cost_to_go(res.problem, res.plan)
    projected = [t for t in range(ctg.T) if ctg.eigvals(t)[0] < 0]
    Hs = sorted({tau - t for tau in projected for t in (0, 5, 17) if 1 <= tau - t <= 50})
    curve = shoot_task(res, Hs, rho=rho, backend="qpsolvers", solver="daqp")
    assert np.max(np.abs(curve.relative_excess)) < 1e-8, curve.relative_excess
    dx = max(np.max(np.abs(r.x - res.plan.x)) for r in curve.sweep.results)
    assert dx < 1e-7, dx
