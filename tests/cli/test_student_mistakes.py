"""What a student's typical mistake gets: a library exception that names the term, and for
the CLI one line on stderr and exit code 2 (classroom issue)."""

from __future__ import annotations

import subprocess
import sys

import cvxpy as cp
import numpy as np
import pytest

from acmpc_lib.errors import NonConvexTermError, ProblemDefinitionError
from acmpc_lib.mpc import ACMPC, MPCConfig
from acmpc_lib.mpc.cost_to_go import build_cost_to_go
from acmpc_lib.solvers import solve
from acmpc_lib.tasks.oned import oned_problem


@pytest.fixture(scope="module")
def oned():
    problem = oned_problem(T=20)
    plan = solve(problem, method="al")
    return plan, build_cost_to_go(problem, plan)


def _step(oned, extra_cost, H=4, t=3):
    plan, ctg = oned
    mpc = ACMPC(plan, ctg, MPCConfig(H=H, extra_cost=extra_cost))
    prefix = np.vstack([plan.problem.prefix, plan.x])[t:t + 2]
    return mpc.make_step(t, prefix)


def test_convex_student_term_changes_the_step_as_predicted(oned):
    plan, _ = oned
    base = _step(oned, None)
    # a very heavy pull of every predicted position to 0.3 dominates the step
    pulled = _step(oned, lambda x: 1e6 * cp.sum_squares(x - 0.3))
    assert not np.allclose(base.x, pulled.x)
    assert abs(float(pulled.x[0]) - 0.3) < 1e-3
    # a zero-weight term leaves the step as it was
    same = _step(oned, lambda x: 0.0 * cp.sum_squares(x))
    np.testing.assert_allclose(same.x, base.x, atol=1e-8)


@pytest.mark.parametrize("term, words", [
    (lambda x: -cp.sum_squares(x), "concave"),
    (lambda x: cp.sum(cp.sqrt(x)), "not convex"),
    (lambda x: x[:, 0] @ x[:, 0], "not convex"),
    (lambda x: cp.square(x), "scalar"),
    (lambda x: 3.0, "not a cvxpy expression"),
])
def test_non_convex_or_malformed_term_is_explained(oned, term, words):
    with pytest.raises(NonConvexTermError) as err:
        _step(oned, term)
    text = str(err.value)
    assert "extra_cost" in text and words in text and "Hint:" in text


def test_student_term_needs_the_cvxpy_backend():
    with pytest.raises(ProblemDefinitionError, match="backend='cvxpy'"):
        MPCConfig(H=2, backend="clarabel", extra_cost=lambda x: cp.sum_squares(x))


@pytest.mark.parametrize("args, words", [
    (["oned", "--target", "nan"], "nan"),
    (["oned", "--T", "0"], "T must be"),
    (["plan", "--xi", "-1"], "pull_to_table"),
    (["shoot", "--xi", "0", "--H", "60"], "longer than"),
    (["shoot", "--xi", "0", "--rho", "-1", "--H", "2"], "rho"),
    (["scenario", "3", "--H", "0"], "horizon"),
])
def test_cli_mistakes_print_one_line_and_exit_2(args, words):
    out = subprocess.run([sys.executable, "-m", "acmpc_lib", *args, "--json"],
                         capture_output=True, text=True, timeout=100)
    assert out.returncode == 2
    assert out.stdout == ""
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in out.stderr
