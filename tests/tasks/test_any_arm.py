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
    assert _close(ra.contact_force_fine, rb.contact_force_fine) <= TOL


def test_run_scenario_refuses_a_plan_of_another_xi():
    from acmpc_lib.errors import ProblemDefinitionError

    config = TaskConfig(T=10)
    planned = plan_task(config)
    with pytest.raises(ProblemDefinitionError, match="xi"):
        run_scenario(1, {"aclqr": 1}, scenario_config(1, xi=0.5), n_jobs=1, planned=planned)
