"""The chapter 11 comparison: rows, the cvxpy/Clarabel closed loops agree, step explanation."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.studies.nmpc_compare import (
    StepExplainer,
    compare_controllers,
    measured_prefix,
)


@pytest.fixture(scope="module")
def comparison():
    return compare_controllers((3,), (2,), 1, families=("acmpc", "acmpc_cvxpy", "nmpc"))


def test_rows_and_table(comparison):
    assert {(r.family, r.H) for r in comparison.rows} == {
        ("acmpc", 2), ("acmpc_cvxpy", 2), ("nmpc", 2)}
    for r in comparison.rows:
        assert r.seeds == 1 and r.cost_mean > 0 and r.step_p99_ms >= r.step_median_ms > 0
        assert r.penetration_max_m >= 0
    table = comparison.markdown()
    assert table.count("\n") == 1 + len(comparison.rows)
    with pytest.raises(ProblemDefinitionError):
        comparison.row(3, "nmpc", 7)


def test_both_acmpc_back_ends_give_the_same_closed_loop(comparison):
    """cvxpy and the direct Clarabel path solve the same QP: same trajectory."""
    a = comparison.runs[(3, "acmpc", 2)][0]
    b = comparison.runs[(3, "acmpc_cvxpy", 2)][0]
    np.testing.assert_allclose(a.q, b.q, atol=1e-6)


def test_explanation_scores_both_answers_on_the_true_step(comparison):
    run = comparison.runs[(3, "nmpc", 2)][0]
    explain = StepExplainer(comparison.planned, 2)
    tc = comparison.planned.task.config
    for t in (0, 9, 30):
        e = explain(t, measured_prefix(run, t))
        # NMPC minimises the true step objective: ACMPC's answer cannot score lower
        assert e.parts_nmpc["total"] <= e.parts_acmpc["total"] + 1e-9
        # the NMPC answer is the run's own command at that step (same prefix, same problem)
        np.testing.assert_allclose(e.x_nmpc[0], run.x_next[t], atol=1e-5)
        # the linearised distance is exact at the plan and differs by second order nearby
        d = e.x_acmpc - comparison.planned.plan.x[t:t + 2]
        curv = np.einsum("si,sij,sj->s", d, tc.arm.table_distance_hessian(
            comparison.planned.plan.x[t:t + 2]), d)
        np.testing.assert_allclose(e.table_acmpc - e.linearised_table_acmpc, 0.5 * curv,
                                   atol=10 * np.max(np.abs(d)) ** 3 + 1e-12)
