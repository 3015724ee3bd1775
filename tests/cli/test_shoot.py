"""``acmpc shoot --json``: shape, agreement with an independent shooting, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from acmpc_lib.cli import main
from acmpc_lib.mpc import ACMPC, MPCConfig
from acmpc_lib.mpc.cost_to_go import build_cost_to_go
from acmpc_lib.studies.shooting import forward_shoot
from acmpc_lib.tasks.sliding import TaskConfig, generate_trajectory

KEYS = {"H", "cost", "max_table_violation", "direct_cost", "fallbacks"}


def _run(capsys, *argv) -> dict:
    assert main(["shoot", "--json", *argv]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1   # exactly one JSON object
    return json.loads(out)


@pytest.fixture(scope="module")
def plan_result():
    return generate_trajectory(TaskConfig(xi=0.0))


def test_json_shape_and_direct_cost(capsys, plan_result):
    out = _run(capsys, "--xi", "0", "--rho", "0", "--H", "1", "2", "5")
    assert KEYS <= set(out)
    assert out["H"] == [1, 2, 5]
    for key in ("cost", "max_table_violation", "fallbacks", "final_violation"):
        assert len(out[key]) == 3, key
    assert out["direct_cost"] == pytest.approx(plan_result.plan.cost, rel=1e-12)
    assert min(out["max_table_violation"]) >= 0.0


def test_cost_and_violation_match_an_independent_shooting(capsys, plan_result):
    """The CLI (direct Clarabel) against forward_shoot through qpsolvers/DAQP, scored here
    with the problem's objective and the robot's kinematics."""
    out = _run(capsys, "--xi", "0", "--rho", "1", "--H", "3", "10")
    ctg = build_cost_to_go(plan_result.problem, plan_result.plan)
    config = plan_result.config
    for H, cost, viol in zip(out["H"], out["cost"], out["max_table_violation"], strict=True):
        run = forward_shoot(ACMPC(plan_result.plan, ctg, MPCConfig(
            H=H, rho=1.0, backend="qpsolvers", solver="daqp")))
        assert plan_result.problem.cost(run.x) == pytest.approx(cost, rel=1e-6)
        height = config.arm.forward_kinematics(run.x)[:, 1] - config.table_height
        assert max(0.0, -height.min()) == pytest.approx(viol, abs=1e-6)


def test_feasible_runs_never_beat_the_direct_optimum(capsys):
    out = _run(capsys, "--xi", "0.025", "--H", "1", "4", "50")
    cost, direct = np.array(out["cost"]), out["direct_cost"]
    feasible = np.array(out["feasible"])
    assert out["lower_bound_holds"]
    assert np.all(cost[feasible] >= direct - 1e-6 * direct)


def test_start_re_solves_the_direct_problem(capsys):
    out = _run(capsys, "--H", "2", "--start", "1.3", "-0.26")
    direct = generate_trajectory(TaskConfig(xi=0.025, start=(1.3, -0.26)))
    assert out["direct_cost"] == pytest.approx(direct.plan.cost, rel=1e-9)
    assert out["start"] == [1.3, -0.26]


def test_bad_horizon_is_one_line_and_exit_2(capsys):
    assert main(["shoot", "--H", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "H" in err


def test_a_horizon_listed_twice_is_refused_not_run_twice(capsys):
    from acmpc_lib.cli import main

    assert main(["shoot", "--H", "5", "10", "5", "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "[5] more than once" in err[0]


def test_every_backend_shoots_the_same_curve(capsys):
    """--backend clarabel | cvxpy | daqp (as in acmpc scenario) and qpsolvers --solver daqp:
    the same QP on every path, so the same costs; daqp is qpsolvers' DAQP, bit for bit."""
    runs = {b: _run(capsys, "--xi", "0.025", "--rho", "1", "--H", "2", "7", "--backend", b)
            for b in ("clarabel", "cvxpy", "daqp")}
    runs["qpsolvers"] = _run(capsys, "--xi", "0.025", "--rho", "1", "--H", "2", "7",
                             "--backend", "qpsolvers", "--solver", "daqp")
    assert (runs["cvxpy"]["backend"], runs["cvxpy"]["solver"]) == ("cvxpy", "clarabel")
    assert (runs["daqp"]["backend"], runs["daqp"]["solver"]) == ("qpsolvers", "daqp")
    assert runs["daqp"]["cost"] == runs["qpsolvers"]["cost"]
    for b in ("cvxpy", "daqp"):
        assert np.allclose(runs[b]["cost"], runs["clarabel"]["cost"], rtol=1e-6, atol=0), b


def test_solver_needs_the_qpsolvers_backend(capsys):
    assert main(["shoot", "--backend", "daqp", "--solver", "osqp", "--H", "2"]) == 2
    err = capsys.readouterr().err
    assert "--solver osqp only applies with --backend qpsolvers" in err and \
        len(err.strip().splitlines()) == 1
