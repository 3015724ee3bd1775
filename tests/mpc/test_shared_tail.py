"""SharedTail: controllers that differ only in H share their shrinking tail steps, and every
result is that of separate controllers, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.mpc import ACMPC, MPCConfig, SharedTail, build_cost_to_go
from acmpc_lib.studies.shooting import forward_shoot, shooting_sweep
from acmpc_lib.tasks.sliding import TaskConfig, generate_trajectory


@pytest.fixture(scope="module")
def planned():
    res = generate_trajectory(TaskConfig(xi=0.025))
    return res.plan, build_cost_to_go(res.problem, res.plan)


@pytest.mark.parametrize("backend", ["cvxpy", "clarabel"])
def test_a_sweep_with_shared_tails_is_separate_controllers_bit_for_bit(planned, backend):
    plan, ctg = planned
    Hs = [1, 7, 30, 50]
    start = plan.problem.prefix + np.array([[0.02, -0.01], [0.02, -0.01]])  # off the plan
    sweep = shooting_sweep(plan, ctg, Hs, rho=1.0, prefix=start, backend=backend)
    for H, run in zip(Hs, sweep.results, strict=True):
        alone = forward_shoot(ACMPC(plan, ctg, MPCConfig(H=H, rho=1.0, backend=backend)),
                              start)
        assert np.array_equal(run.x, alone.x), H
        assert run.cost == alone.cost


def test_the_tail_is_built_once_and_reused(planned):
    plan, ctg = planned
    tail = SharedTail()
    long = ACMPC(plan, ctg, MPCConfig(H=50, backend="clarabel"), shared_tail=tail).setup()
    assert sorted(tail.steps) == list(range(plan.problem.T))  # H = T: every step shrinks
    short = ACMPC(plan, ctg, MPCConfig(H=5, backend="clarabel"), shared_tail=tail).setup()
    T = plan.problem.T
    assert all(short._work[t] is long._work[t] for t in range(T - 5, T))
    assert all(short._work[t] is not long._work[t] for t in range(T - 5))


def test_other_inputs_are_refused_and_relinearization_does_not_share(planned):
    plan, ctg = planned
    tail = SharedTail()
    ACMPC(plan, ctg, MPCConfig(H=5, backend="clarabel"), shared_tail=tail)
    with pytest.raises(ProblemDefinitionError, match="another plan, cost-to-go or configuration"):
        ACMPC(plan, ctg, MPCConfig(H=5, rho=2.0, backend="clarabel"), shared_tail=tail)
    relin = ACMPC(plan, ctg, MPCConfig(H=50, backend="clarabel", linearization="previous"),
                  shared_tail=SharedTail()).setup()
    assert relin._shared is None
    with pytest.raises(ProblemDefinitionError, match="SharedTail"):
        ACMPC(plan, ctg, MPCConfig(H=5), shared_tail={})
