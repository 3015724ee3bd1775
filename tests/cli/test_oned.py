"""``acmpc oned --json``: the cost-to-go fields (V_eigmax, --cost-to-go, --nu)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from acmpc_lib.cli import main
from acmpc_lib.mpc.cost_to_go import build_cost_to_go
from acmpc_lib.solvers import solve
from acmpc_lib.tasks.oned import oned_problem


def _run(capsys, *argv) -> dict:
    assert main(["oned", "--json", *argv]) == 0
    return json.loads(capsys.readouterr().out)


def test_eigmax_matches_the_library(capsys):
    out = _run(capsys, "--T", "20", "--nu", "100")
    problem = oned_problem(T=20)
    ctg = build_cost_to_go(problem, solve(problem, "sqp"), nu=100.0)
    assert np.allclose(out["V_eigmax"], ctg.eigmax(), rtol=1e-9)
    assert len(out["V_eigmax"]) == 21 and out["cost_to_go_nu"] == 100.0
    assert out["direct_cost"] == out["cost"]


def test_exact_mode_and_bad_nu(capsys):
    out = _run(capsys, "--T", "20", "--cost-to-go", "exact")
    assert out["cost_to_go"] == "exact" and out["cost_to_go_nu"] is None
    pen = _run(capsys, "--T", "20", "--nu", "1e6")
    # far from the end the penalised eigenvalues approach the exact ones
    assert abs(pen["V_eigmax"][5] - out["V_eigmax"][5]) < 1e-3 * out["V_eigmax"][5]
    assert main(["oned", "--json", "--nu", "-1"]) == 2
    assert "nu" in capsys.readouterr().err


def test_shooting_cost_equals_direct_cost_for_the_lq_example(capsys):
    for H in ("1", "5"):
        out = _run(capsys, "--T", "20", "--H", H, "--cost-to-go", "exact")
        assert out["H"] == int(H)
        assert abs(out["shooting_cost"] - out["direct_cost"]) < 1e-9 * out["direct_cost"]
        assert out["shooting_constraint_violation"] < 1e-9


def test_tol_outside_its_range_is_one_line_and_exit_2(capsys):
    for bad in ("inf", "nan", "1e9", "0", "abc", "-1"):
        assert main(["oned", "--json", "--tol", bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--tol" in err[0] and "Traceback" not in err[0]


def test_long_horizon_reaches_the_closed_form(capsys):
    out = _run(capsys, "--T", "1000", "--H", "1")
    closed = 12.0 / (999 * 1000 * 1001)
    assert out["converged"] is True
    assert abs(out["cost"] - closed) <= 1e-6 * closed
    # forward shooting cannot beat the direct optimum (chapter 2)
    assert out["shooting_cost"] >= out["direct_cost"] * (1 - 1e-9)


@pytest.mark.parametrize("T,H", [(10000, 10000), (2000, 2000), (10000, 51), (708, 708)])
def test_T_times_H_is_capped_before_any_work_with_the_estimate(T, H, capsys):
    """Issue 25.4: memory grows with T x H; T = H = 2000 took 2.4 GB, 10000 ran out."""
    assert main(["oned", "--T", str(T), "--H", str(H), "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "above the cap 500,000" in err[0] and " MB" in err[0]
    assert f"--H <= {500_000 // T}" in err[0]


def test_the_T_x_H_cap_admits_what_it_says():
    from acmpc_lib.cli.oned import check_shooting_work

    check_shooting_work(10000, 50)
    check_shooting_work(707, 707)


def test_mu_and_nu_of_an_sqp_plan_are_null_with_their_reason(capsys):
    out = _run(capsys, "--T", "2")
    assert out["mu"] is None and out["nu"] is None
    assert "SQP" in out["mu_reason"] and out["nu_reason"] == out["mu_reason"]
    al = _run(capsys, "--T", "20", "--method", "al")
    assert al["mu"] > 0 and al["nu"] > 0 and "mu_reason" not in al and "nu_reason" not in al
    exact = _run(capsys, "--T", "20", "--cost-to-go", "exact")
    assert exact["cost_to_go_nu"] is None and "equalities" in exact["cost_to_go_nu_reason"]
