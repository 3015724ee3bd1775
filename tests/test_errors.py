"""Bad input gives a library exception naming the term and the time step, never a silent answer."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from acmpc_lib.arm.robot import ArmParameters
from acmpc_lib.controllers.pid import PIDGains
from acmpc_lib.errors import InfeasibleProblemError, ProblemDefinitionError
from acmpc_lib.komo import KOMOProblem, acceleration, cost, equality, inequality, position
from acmpc_lib.solvers import solve, straight_line_guess
from acmpc_lib.tasks.oned import oned_problem
from acmpc_lib.tasks.sliding import TaskConfig


def _base_terms(T=10):
    return [cost("acceleration", acceleration(1), range(T)),
            equality("final_position", position(1), T - 1, target=np.array([1.0]))]


def test_wrong_initial_guess_shape():
    p = oned_problem(T=10)
    with pytest.raises(ProblemDefinitionError, match="shape"):
        solve(p, "sqp", np.zeros((3, 1)))


@pytest.mark.parametrize("method", ["sqp", "al"])
def test_nan_in_initial_guess_names_time_step(method):
    p = oned_problem(T=10)
    x0 = np.zeros((10, 1))
    x0[4] = np.nan
    with pytest.raises(ProblemDefinitionError) as exc:
        solve(p, method, x0)
    assert exc.value.time_step == 4


def test_nan_target_names_term():
    with pytest.raises(ProblemDefinitionError) as exc:
        KOMOProblem(10, np.zeros((2, 1)), [cost("goal", position(1), [9],
                                                target=np.array([np.nan]))])
    assert exc.value.term == "goal"


def test_nan_prefix():
    with pytest.raises(ProblemDefinitionError, match="prefix"):
        KOMOProblem(10, np.array([[0.0], [np.nan]]), _base_terms())


def test_negative_weight_names_term():
    with pytest.raises(ProblemDefinitionError) as exc:
        KOMOProblem(10, np.zeros((2, 1)), [cost("smooth", acceleration(1), range(10), -1.0)])
    assert exc.value.term == "smooth" and "negative" in str(exc.value)


def test_empty_time_set_names_term():
    with pytest.raises(ProblemDefinitionError) as exc:
        KOMOProblem(10, np.zeros((2, 1)), [cost("smooth", acceleration(1), [])])
    assert exc.value.term == "smooth" and "empty" in str(exc.value)


def test_out_of_range_time_names_step():
    with pytest.raises(ProblemDefinitionError) as exc:
        KOMOProblem(10, np.zeros((2, 1)), [equality("goal", position(1), 10)])
    assert exc.value.term == "goal" and exc.value.time_step == 10


def test_wrong_target_shape():
    with pytest.raises(ProblemDefinitionError, match="target"):
        KOMOProblem(10, np.zeros((2, 1)), [equality("goal", position(1), 9, target=np.ones(3))])


def test_feature_order_above_problem_order():
    with pytest.raises(ProblemDefinitionError, match="order"):
        KOMOProblem(10, np.zeros((1, 1)), _base_terms())


@pytest.mark.parametrize("bad", [{"T": 0}, {"k": 4}, {"target": np.nan}])
def test_oned_bad_arguments(bad):
    with pytest.raises(ProblemDefinitionError):
        oned_problem(**bad)


def test_unknown_method():
    with pytest.raises(ProblemDefinitionError, match="method"):
        solve(oned_problem(T=5), "newton")


def test_straight_line_bad_target():
    with pytest.raises(ProblemDefinitionError):
        straight_line_guess(oned_problem(T=5), [1.0, 2.0])


@pytest.mark.parametrize("method", ["sqp", "al"])
def test_contradictory_equalities_are_named(method):
    # T = 1: x_0 = 1 (final position) and x_0 = x_{-1} = 0 (final velocity) contradict.
    with pytest.raises(InfeasibleProblemError) as exc:
        solve(oned_problem(T=1), method)
    msg = str(exc.value)
    assert "final_position" in msg and "final_velocity" in msg
    assert exc.value.time_step == 0


@pytest.mark.parametrize("method", ["sqp", "al"])
def test_contradictory_inequality_and_equality(method):
    T = 8
    p = KOMOProblem(T, np.zeros((2, 1)), [
        *_base_terms(T),
        inequality("ceiling", position(1), range(T), target=np.array([0.5])),  # x <= 0.5
    ])
    with pytest.raises(InfeasibleProblemError) as exc:
        solve(p, method)
    assert "ceiling" in str(exc.value) and "final_position" in str(exc.value)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "acmpc_lib", "oned", *args],
                          capture_output=True, text=True, timeout=100)


@pytest.mark.parametrize("args", [("--T", "0"), ("--T", "1"), ("--T", "1", "--method", "al")])
def test_cli_bad_input_is_one_line(args):
    res = _cli(*args, "--json")
    assert res.returncode != 0
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr
    assert "error" in lines[0]


@pytest.mark.parametrize("make, words", [
    (lambda: PIDGains(omega="1"), "omega must be a number"),
    (lambda: TaskConfig(xi="0.1"), "xi must be a number"),
    (lambda: TaskConfig(T="50"), "T must be a whole number"),
    (lambda: TaskConfig(T=50.0), "T must be a whole number"),
    (lambda: ArmParameters(m_ee="5"), "m_ee must be a number"),
    (lambda: ArmParameters(g=True), "g must be a number"),
])
def test_constructors_name_a_wrong_type(make, words):
    with pytest.raises(ProblemDefinitionError, match=words):
        make()


def test_sliding_extension_config_names_a_wrong_type():
    from acmpc_lib.controllers.sliding_extension import SlidingExtensionConfig

    with pytest.raises(ProblemDefinitionError, match="target_force must be a number"):
        SlidingExtensionConfig(target_force="strong")
    with pytest.raises(ProblemDefinitionError, match="lead_steps must be a whole number"):
        SlidingExtensionConfig(lead_steps=2.5)
