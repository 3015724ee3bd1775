"""The sliding task (5.5): features, KKT, the true table constraint, multistart, contact."""

from __future__ import annotations

import io
import json
import math
from contextlib import redirect_stdout

import numpy as np
import pytest

from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.cli import main
from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.komo.finite_differences import numerical_hessian, numerical_jacobian
from acmpc_lib.tasks.sliding import (
    KKT_TOLERANCE,
    TaskConfig,
    classify_optimum,
    contact_summary,
    generate_trajectory,
    initial_guesses,
    table_distance_feature,
    table_task,
)

XIS = (0.0, 0.01, 0.025, 0.1)


@pytest.fixture(scope="module")
def results():
    """One multistart (elbow-down and elbow-up guesses, AL) per xi."""
    out = {}
    for xi in XIS:
        config = TaskConfig(xi=xi)
        g = initial_guesses(config)
        out[xi] = generate_trajectory(config, method="al",
                                      guesses={k: g[k] for k in ("elbow_down", "elbow_up")})
    return out


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_table_feature_derivatives_match_finite_differences(sign):
    rng = np.random.default_rng(3)
    f = table_distance_feature(TwoLinkArm(), -0.65, sign=sign)
    xs = rng.uniform(-math.pi, math.pi, size=(6, 1, 2))
    np.testing.assert_allclose(f.jacobian(xs), numerical_jacobian(f, xs), atol=1e-8)
    w = rng.normal(size=(6, 1))
    np.testing.assert_allclose(f.hessian(xs, w), numerical_hessian(f, xs, w), atol=1e-6)


def test_table_feature_is_the_height_above_the_table():
    arm, q = TwoLinkArm(), np.array([[0.3, 1.1], [math.pi / 2, 0.0]])
    f = table_distance_feature(arm, -0.65)
    np.testing.assert_allclose(f.value(q[:, None, :])[:, 0],
                               arm.forward_kinematics(q)[:, 1] + 0.65, atol=1e-14)


def test_problem_structure():
    config = TaskConfig(xi=0.05, T=20)
    p = table_task(config)
    assert [t.name for t in p.terms] == ["acceleration", "pull_to_table", "table",
                                         "final_position", "final_velocity"]
    assert (p.T, p.k, p.n, p.num_ineq, p.num_eq) == (20, 2, 2, 20, 4)
    assert p.term("pull_to_table").weight == 0.05
    np.testing.assert_array_equal(p.prefix, [config.start, config.start])


@pytest.mark.parametrize("xi", XIS)
def test_kkt_feasibility_and_true_table_constraint(results, xi):
    res = results[xi]
    plan, config = res.plan, res.config
    assert plan.kkt.max <= KKT_TOLERANCE
    # the true table constraint, from the kinematics directly (not from the feature)
    height = config.arm.forward_kinematics(plan.x)[:, 1] - config.table_height
    assert height.min() >= -1e-9
    np.testing.assert_allclose(plan.x[-2:], [config.target, config.target], atol=1e-9)
    # the reported cost is the objective of (5.5) recomputed by hand
    X = np.vstack([config.prefix, plan.x])
    acc = X[2:] - 2 * X[1:-1] + X[:-2]
    assert plan.cost == pytest.approx(np.sum(acc**2) + xi * np.sum(height**2), rel=1e-10)


def test_sqp_and_al_agree():
    config = TaskConfig(xi=0.025)
    guess = {"elbow_down": initial_guesses(config)["elbow_down"]}
    al = generate_trajectory(config, method="al", guesses=guess).plan
    sqp = generate_trajectory(config, method="sqp", guesses=guess).plan
    assert sqp.kkt.max <= KKT_TOLERANCE
    assert abs(al.cost - sqp.cost) <= 1e-8
    np.testing.assert_allclose(al.x, sqp.x, atol=1e-5)
    np.testing.assert_allclose(al.multipliers("table"), sqp.multipliers("table"), atol=1e-5)


@pytest.mark.parametrize("xi", XIS)
def test_multipliers_nonnegative_and_zero_off_contact(results, xi):
    c = results[xi].contact
    assert c.multiplier.min() >= -1e-12
    off = c.distance > 1e-6
    assert np.all(np.abs(c.multiplier[off]) <= 1e-7)
    assert c.num_active >= 1 and c.multiplier.max() > 0


def test_multipliers_are_the_sensitivity_to_the_table_height(results):
    """Envelope theorem: dJ*/dy_table = sum_s lambda_s - 2 xi sum_s D_c(x_s)."""
    res = results[0.025]
    config, c = res.config, res.contact
    predicted = c.multiplier.sum() - 2 * config.xi * c.distance.sum()
    eps = 1e-4
    guess = {"elbow_down": res.plan.x}
    costs = [generate_trajectory(TaskConfig(xi=config.xi, table_height=config.table_height + s),
                                 guesses=guess).plan.cost for s in (eps, -eps)]
    fd = (costs[0] - costs[1]) / (2 * eps)
    assert fd == pytest.approx(predicted, rel=1e-3)


def test_multistart_keeps_the_best_and_finds_two_optima(results):
    for res in results.values():
        converged = [c for c in res.candidates if c.converged]
        assert res.plan.cost <= min(c.cost for c in converged) + 1e-9
        assert set(res.distinct_optima) == {"elbow-down", "elbow-up"}
        assert res.distinct_optima["elbow-down"] < res.distinct_optima["elbow-up"]
        assert res.optimum == "elbow-down"


def test_guesses_are_labelled_as_documented():
    config = TaskConfig()
    g = initial_guesses(config)
    assert set(g) == {"straight_line", "elbow_down", "elbow_up", "winding"}
    assert all(x.shape == (config.T, 2) for x in g.values())
    for name in ("elbow_down", "elbow_up", "winding"):
        assert classify_optimum(config, g[name]) == name.replace("_", "-")
        np.testing.assert_allclose(g[name][-1], config.target)
    # the straight line goes through the table, which is why the task is non-convex
    assert table_task(config).constraint_violation(g["straight_line"]) > 0.1


def test_sliding_phase_grows_with_xi(results):
    """Measured: the sliding phase lengthens and first contact comes earlier as xi grows."""
    contacts = [results[xi].contact for xi in XIS]
    steps = [c.sliding_steps for c in contacts]
    first = [c.first_contact_step for c in contacts]
    assert all(a < b for a, b in zip(steps, steps[1:], strict=False))
    assert all(a > b for a, b in zip(first, first[1:], strict=False))


def test_contact_summary_times(results):
    res = results[0.025]
    c = contact_summary(res.plan, tau=0.02)
    assert c.first_contact_time_s == pytest.approx((c.first_contact_step + 1) * 0.02)
    assert c.sliding_steps == c.last_contact_step - c.first_contact_step + 1
    assert set(c.active_steps) <= set(range(c.first_contact_step, c.last_contact_step + 1))


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ProblemDefinitionError, match="pull_to_table"):
        TaskConfig(xi=-0.1)
    with pytest.raises(ProblemDefinitionError, match="start"):
        TaskConfig(start=(0.0, float("nan")))
    with pytest.raises(ProblemDefinitionError, match="shape"):
        generate_trajectory(TaskConfig(), guesses={"bad": np.zeros((3, 2))})


def test_cli_plan_json():
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert main(["plan", "--xi", "0.01", "--json"]) == 0
    out = json.loads(buf.getvalue())
    for key in ("xi", "cost", "x", "lambda_table", "kkt_residual", "active_steps",
                "first_contact_step", "solve_time_s"):
        assert key in out
    x = np.array(out["x"])
    assert x.shape == (50, 2) and len(out["lambda_table"]) == 50
    assert out["kkt_residual"] <= KKT_TOLERANCE
    assert out["cost"] == pytest.approx(table_task(TaskConfig(xi=0.01)).cost(x), rel=1e-9)
    assert out["first_contact_step"] == min(out["active_steps"])


def test_cli_plan_rejects_negative_xi(capsys):
    assert main(["plan", "--xi", "-1"]) == 2
    assert "pull_to_table" in capsys.readouterr().err
