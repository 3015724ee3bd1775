"""CompiledSteps: controllers of one problem compile each cvxpy step structure once, and every
result is that of controllers that compiled their own, bit for bit."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.mpc import ACMPC, CompiledSteps, MPCConfig, build_cost_to_go
from acmpc_lib.studies.shooting import forward_shoot
from acmpc_lib.tasks.sliding import TaskConfig, generate_trajectory

CONFIGS = [MPCConfig(H=3, rho=1.0), MPCConfig(H=5, rho=0.3), MPCConfig(H=3, rho=0.0)]


@pytest.fixture(scope="module")
def planned():
    res = generate_trajectory(TaskConfig(xi=0.025))
    start = res.problem.prefix + np.array([[0.02, -0.01], [0.02, -0.01]])  # off the plan
    return res.plan, build_cost_to_go(res.problem, res.plan), start


def keys(ctrl: ACMPC) -> set:
    return {step.structure.key for step in ctrl._steps}


def test_shared_compiled_steps_give_the_separate_controllers_results_bit_for_bit(planned):
    plan, ctg, start = planned
    cache = CompiledSteps()
    shared = [ACMPC(plan, ctg, cfg, compiled=cache) for cfg in CONFIGS]
    alone = [ACMPC(plan, ctg, cfg) for cfg in CONFIGS]
    # interleaved: each shared controller runs after the others have used the cache
    runs = [forward_shoot(c, start) for c in shared]
    again = forward_shoot(shared[0], start)
    for cfg, run, own in zip(CONFIGS, runs, alone, strict=True):
        ref = forward_shoot(own, start)
        assert np.array_equal(run.x, ref.x), cfg
        assert run.cost == ref.cost
    assert np.array_equal(again.x, runs[0].x)
    # one compiled problem per distinct structure of all three, fewer than they had alone
    distinct = set().union(*(keys(c) for c in shared))
    assert set(k for k, _ in cache.problems) == distinct
    assert len(cache.problems) < sum(len(keys(c)) for c in alone)
    # H = 3 at rho = 1 and at rho = 0: the same structures, nothing compiled twice
    assert keys(shared[0]) == keys(shared[2])


def test_a_students_term_is_compiled_apart(planned):
    """Another ``extra_cost`` is another problem: it never reuses one compiled without it."""
    plan, ctg, start = planned
    cache = CompiledSteps()
    plain = ACMPC(plan, ctg, MPCConfig(H=3), compiled=cache).setup()
    n_plain = len(cache.problems)

    def brake(x):
        return 50.0 * cp.sum_squares(x[:, 1])

    student = ACMPC(plan, ctg, MPCConfig(H=3, extra_cost=brake), compiled=cache)
    with_term = forward_shoot(student, start)
    assert len(cache.problems) == 2 * n_plain
    assert {f for _, f in cache.problems} == {None, brake}
    assert not np.array_equal(with_term.x, forward_shoot(plain, start).x)
    assert np.array_equal(with_term.x, forward_shoot(
        ACMPC(plan, ctg, MPCConfig(H=3, extra_cost=brake)), start).x)


def test_a_wrong_cache_is_named(planned):
    plan, ctg, _ = planned
    with pytest.raises(ProblemDefinitionError, match="compiled must be a CompiledSteps"):
        ACMPC(plan, ctg, MPCConfig(H=3), compiled={})
