"""The whole chain (plan, cost-to-go, closed loop, metrics) on any arm model (issue 27).

The pinocchio model of the thesis's arm (``data/robots/two_link.urdf``) must give the exact
model's numbers through every stage: its M, F, p and J agree to ~1e-13 (tests/arm), and the
stages only ever see the protocol, so plan, multipliers, cost-to-go and a closed loop with
noise and a push agree to round-off amplified by the solvers (bounded here by 1e-8).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio", reason="pin is pinned in environment.txt")

from acmpc_lib.arm.pinocchio_arm import course_robot  # noqa: E402
from acmpc_lib.arm.robot import TwoLinkArm  # noqa: E402
from acmpc_lib.studies.scenarios import (  # noqa: E402
    plan_task,
    run_scenario,
    scenario_config,
)
from acmpc_lib.tasks.sliding import TaskConfig, initial_guesses  # noqa: E402

TOL = 1e-8


def _close(a: np.ndarray, b: np.ndarray) -> float:
    """Largest difference relative to the size of the entries (absolute below 1)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(a)), initial=0.0))


def test_the_pinocchio_two_link_arm_gives_the_exact_models_chain():
    """Plan (x, multipliers, cost), V_t/v_t/theta_t and scenario 3 (seed 0, ACMPC H = 10,
    torque noise and the push) on the URDF arm equal the exact model's to 1e-8. One initial
    guess (the straight line, the default multistart's winner; the others run the same
    solver on the same functions) keeps the plans at ~0.5 s. About 2 s in all, because the
    closed loop has to run twice, once per model (the URDF model's alone ~0.9 s: pinocchio
    is called per state and RK4 substep)."""
    config = TaskConfig()
    guesses = {"straight_line": initial_guesses(config)["straight_line"]}
    exact = plan_task(config, guesses)
    urdf = plan_task(TaskConfig(arm=course_robot("two-link")), guesses)
    assert isinstance(exact.task.config.arm, TwoLinkArm)
    assert not isinstance(urdf.task.config.arm, TwoLinkArm)

    a, b = exact.plan, urdf.plan
    assert b.kkt.scaled_max <= 1e-8
    assert _close(a.x, b.x) <= TOL
    assert abs(a.cost - b.cost) <= TOL * max(1.0, abs(a.cost))
    for term in ("table", "final_position", "final_velocity"):
        assert _close(a.multipliers(term), b.multipliers(term)) <= TOL, term
    assert np.array_equal(exact.sliding_steps, urdf.sliding_steps)
    assert exact.sliding_steps.size > 0  # the plan slides: the table term is exercised
    for name in ("V", "v", "theta"):
        assert _close(getattr(exact.cost_to_go, name), getattr(urdf.cost_to_go, name)) <= TOL

    cfg = scenario_config(3)
    runs = [run_scenario(3, {"acmpc_h10": 10}, cfg, seed=0, n_jobs=1, planned=p)
            for p in (exact, urdf)]
    (ra,), (rb,) = (r.runs["acmpc_h10"] for r in runs)
    (ma,), (mb,) = (r.metrics["acmpc_h10"] for r in runs)
    assert np.max(np.abs(ra.u_applied - ra.u)) > 1.0  # the noise is on (same seed, same draw)
    assert _close(ra.q, rb.q) <= TOL
    assert _close(ra.u, rb.u) <= TOL
    assert abs(ma.cost - mb.cost) <= TOL * max(1.0, abs(ma.cost))
    # the contact force is a stiff function of the position (the table's spring and damper):
    # the loops' ~1e-11 rad agreement shows in it amplified, so it is compared at the scale of
    # the run's forces (its peak, a few hundred N), as the cost is at the cost's
    fa, fb = (np.asarray(r.contact_force_fine, float) for r in (ra, rb))
    assert np.max(np.abs(fa - fb)) <= TOL * max(1.0, float(np.max(np.abs(fa))))


def test_run_scenario_refuses_a_plan_of_another_xi():
    from acmpc_lib.errors import ProblemDefinitionError

    config = TaskConfig(T=10)
    planned = plan_task(config)
    with pytest.raises(ProblemDefinitionError, match="xi"):
        run_scenario(1, {"aclqr": 1}, scenario_config(1, xi=0.5), n_jobs=1, planned=planned)


def test_every_stage_runs_on_the_three_link_planar_arm():
    """Plan -> cost-to-go -> ACMPC closed loop -> metrics on a three-joint arm, each stage
    checked against its own mathematics: the plan is a KKT point inside the joint limits that
    slides on the table; the cost-to-go's policy returns the plan at its separators; and with
    no noise, no push and the exact seam ACMPC (H = 10) reproduces the plan (issue 13.1's
    property: cost within 0.1 %, 5e-3 rad at every instant, first contact at the plan's).
    About 2 s (one straight-line guess: ~0.4 s of planning): the closed loop's exact seam
    integrates the URDF arm with RK4 for each of its Gauss-Newton iterations, ~1 s, and a
    much shorter task would not slide."""
    from acmpc_lib.mpc.cost_to_go import build_cost_to_go
    from acmpc_lib.tasks.three_link import three_link_task

    config = three_link_task()
    arm, T, n = config.arm, config.T, 3
    guesses = initial_guesses(config)
    for name in ("elbow_down", "elbow_up"):  # the via poses touch the table (q1 = 0)
        via = guesses[name][T // 2 - 1]
        assert via[0] == 0.0 and via[2] == 0.0
        assert abs(float(arm.table_distance(via, config.table_height))) <= 1e-9
    planned = plan_task(config, {"straight_line": guesses["straight_line"]})

    plan = planned.plan
    assert plan.x.shape == (T, n) and plan.kkt.scaled_max <= 1e-8
    np.testing.assert_allclose(plan.x[-1], config.target, atol=1e-8)
    gap = arm.table_distance(plan.x, config.table_height)
    assert gap.min() >= -1e-8 and planned.sliding_steps.size >= 5
    assert np.all(plan.multipliers("table")[:, 0] >= 0)
    assert np.max(arm.joint_limits.violation(plan.x)) == 0.0
    assert planned.task.optimum in ("elbow-down", "elbow-up")

    ctg = planned.cost_to_go
    assert ctg.V.shape == (T + 1, 2 * n, 2 * n)
    assert min(np.linalg.eigvalsh(V)[0] for V in ctg.V) >= -1e-12
    # the plan is a stationary point of the fixed augmented Lagrangian, so Bellman's policy
    # at the plan's separators is the plan (to the solver's KKT tolerance)
    raw = build_cost_to_go(plan.problem, plan)
    for cg in (raw, ctg):
        worst = max(np.abs(cg.policy(t, raw.z_plan[t]) - plan.x[t]).max() for t in range(T))
        assert worst <= 1e-6

    cfg = scenario_config(1, noise_sigma=0.0, seam="exact")
    run = run_scenario(1, {"acmpc_h10": 10}, cfg, seed=0, n_jobs=1, planned=planned)
    (res,), (m,) = run.runs["acmpc_h10"], run.metrics["acmpc_h10"]
    assert res.q.shape == (T + 1, n) and res.ee.shape == (T + 1, 2)
    assert m.cost == pytest.approx(plan.cost, rel=1e-3)
    assert np.abs(res.q - res.plan_at_instants).max() <= 5e-3
    assert m.max_plan_error_rad <= 5e-3 and m.fallbacks == 0
    first = (planned.task.contact.first_contact_step + 1) * config.tau
    assert abs(m.first_contact_time - first) <= config.tau
    assert m.contact_force_max > 0


def test_the_three_link_task_refuses_other_arms_and_unreachable_poses():
    from acmpc_lib.errors import ProblemDefinitionError
    from acmpc_lib.tasks.three_link import three_link_task

    with pytest.raises(ProblemDefinitionError, match="three joints"):
        three_link_task(TwoLinkArm())
    arm = course_robot("three-link-planar")
    with pytest.raises(ProblemDefinitionError, match="below the table"):
        three_link_task(arm, start=(0.0, 0.0, 0.0))  # hanging down: 0.35 m into the table
    with pytest.raises(ProblemDefinitionError, match="joint limits"):
        three_link_task(arm, target=(-np.pi / 2, np.pi / 2, 3.0))
    with pytest.raises(ProblemDefinitionError, match="3 finite joint angles"):
        TaskConfig(arm=arm)  # the two-link default start does not fit three joints
