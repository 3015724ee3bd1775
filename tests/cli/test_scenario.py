"""``acmpc scenario``: nothing clipped, nothing ignored (issue 25.2)."""

from __future__ import annotations

import json

import pytest

from acmpc_lib.cli import main
from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.studies.scenarios import check_horizon, horizon_of, is_horizon_controller


def _error(argv: list[str], capsys) -> str:
    assert main(["scenario", *argv, "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


@pytest.mark.parametrize("name", ["acmpc_h51", "acmpc_h999", "acmpc_exact_h51", "nmpc_h51",
                                  "acmpc_h0", "acmpc_h" + "9" * 5000])
def test_a_horizon_beyond_the_task_in_a_name_is_rejected_like_H(name, capsys):
    err = _error(["1", "--controllers", f"{name},acmpc_h50"], capsys)
    assert "not clipped" in err and len(err) < 400
    assert "T = 50" in err or "below 1" in err


def test_horizon_helpers():
    assert horizon_of("acmpc_h12", 5, 50) == 12 and horizon_of("acmpc", 7, 50) == 7
    assert horizon_of("replanning", 5, 50) == 50 and horizon_of("pid", 5, 50) is None
    assert check_horizon("acmpc_h50", 50, 50) == 50
    with pytest.raises(ProblemDefinitionError, match="longer than the task"):
        check_horizon("acmpc_h51", 51, 50)
    assert not is_horizon_controller("acmpc_h\u0663")  # an Arabic-Indic three
    assert not is_horizon_controller("acmpc_h+5") and is_horizon_controller("nmpc_h7")


@pytest.mark.parametrize("argv,word", [
    (["1", "--pid-omega", "10"], "--pid-omega"),
    (["3", "--controllers", "pid,pid_ct", "--rho", "2"], "--rho"),
    (["4", "--extension", "--controllers", "acmpc"], "acmpc_extended"),
    (["1", "--H", "5", "--controllers", "acmpc_h10"], "--H 5"),
    (["2", "--H", "5", "10", "--controllers", "acmpc_h10"], "--H 5"),
    (["1", "--jobs", "1", "--scheduler", "127.0.0.1:1"], "--jobs"),
])
def test_an_option_the_selection_would_ignore_is_rejected_with_why(argv, word, capsys):
    err = _error(argv, capsys)
    assert word in err and "ignored" in err


def test_params_report_the_horizons_that_ran(capsys):
    assert main(["scenario", "1", "--controllers", "acmpc_h2", "--noise-sigma", "0",
                 "--jobs", "1", "--json"]) == 0
    params = json.loads(capsys.readouterr().out)["params"]
    assert params["horizons"] == {"acmpc_h2": 2}
    assert params["H"] is None and "acmpc" in params["H_reason"]


def test_a_controller_named_twice_and_too_many_runs_are_refused(capsys):
    assert "more than once" in _error(["1", "--controllers", "acmpc,acmpc"], capsys)
    names = ",".join(f"acmpc_h{h}" for h in range(1, 8))
    err = _error(["3", "--controllers", names, "--seeds", "200"], capsys)
    assert "1400 closed-loop runs, above the cap 1200" in err and "171 seeds" in err


@pytest.mark.parametrize("field, value", [("noise_sigma", "1"), ("H", "5"), ("rho", None),
                                          ("tolerance", float("nan")), ("pid_omega", True),
                                          ("table_offset", float("inf"))])
def test_scenario_config_names_wrong_types(field, value):
    from acmpc_lib.studies.scenarios import ScenarioConfig

    with pytest.raises(ProblemDefinitionError, match=f"{field} must be a finite number"):
        ScenarioConfig(**{field: value})


def test_any_scenario_runs_the_named_controllers_noise_free(capsys):
    """Scenario 1 without noise for the PIDs and the ACLQR (issue 21's table): the PIDs
    follow the ACLQR's noise-free run, which is their reference, to round-off."""
    assert main(["scenario", "1", "--noise-sigma", "0", "--controllers", "aclqr,pid",
                 "--jobs", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    ctrl = out["controllers"]
    assert set(ctrl) == {"aclqr", "pid"}
    assert ctrl["pid"]["cost"] == pytest.approx(ctrl["aclqr"]["cost"], rel=1e-9)
    assert ctrl["pid"]["cost"] <= 1.02 * out["plan_cost"]


def test_every_backend_runs_the_same_closed_loop(capsys):
    """--backend: the same step QP through Clarabel directly, through cvxpy and through the
    DAQP workspace; the noise-free loop's cost agrees to the solvers' precision."""
    out = {}
    for backend in ("clarabel", "cvxpy", "daqp"):
        assert main(["scenario", "1", "--H", "2", "--noise-sigma", "0", "--backend", backend,
                     "--json"]) == 0
        out[backend] = json.loads(capsys.readouterr().out)
    params = {b: (r["params"]["backend"], r["params"]["solver"]) for b, r in out.items()}
    assert params == {"clarabel": ("clarabel", None), "cvxpy": ("cvxpy", None),
                      "daqp": ("qpsolvers", "daqp")}
    assert "own solver" in out["cvxpy"]["params"]["solver_reason"]  # a null says why
    cost = {b: r["controllers"]["acmpc"]["cost"] for b, r in out.items()}
    assert all(r["controllers"]["acmpc"]["fallbacks"] == 0 for r in out.values())
    assert max(abs(c / cost["clarabel"] - 1.0) for c in cost.values()) < 1e-6, cost


def test_the_ur5_runs_the_wipes_scenario_and_the_options_replace_its_numbers(capsys):
    """``--robot ur5``: scenario 3 is chapter 12's wipe (the push on the tool, the noise per
    joint from the ratings, omega tau kept, the 0.02 rad band), computed from the URDF's
    ratings here; ``--noise-sigma`` and ``--tolerance`` replace them."""
    pytest.importorskip("pinocchio", reason="pin is pinned in environment.txt")
    from acmpc_lib.arm.pinocchio_arm import course_robot
    from acmpc_lib.studies import wipe

    assert main(["scenario", "3", "--robot", "ur5", "--controllers", "aclqr", "--json"]) == 0
    p = json.loads(capsys.readouterr().out)["params"]
    ratings = course_robot("ur5").joint_limits.torque
    assert p["noise_sigma"] == pytest.approx(list(wipe.NOISE_FRACTION * ratings), rel=1e-15)
    assert p["disturbance_force"] == list(wipe.PUSH_FORCE) and p["tolerance"] == 0.02
    assert p["pid_omega"] * wipe.WIPE_TAU == pytest.approx(wipe.PID_OMEGA_TAU, rel=1e-12)
    assert main(["scenario", "1", "--robot", "ur5", "--controllers", "aclqr", "--noise-sigma",
                 "0", "--tolerance", "0.05", "--json"]) == 0
    p = json.loads(capsys.readouterr().out)["params"]
    assert p["noise_sigma"] == 0.0 and p["tolerance"] == 0.05
    assert p["disturbance_force"] is None
