"""Chapter 10 exercise checks: a correct and a typical wrong answer for each."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers
import scipy.sparse as sp

from acmpc_lib.exercises.ch10 import check_osqp_accuracy, check_qp_size


def _step_like_qp(H: int, seed: int = 0) -> qpsolvers.Problem:
    """A QP shaped like an ACMPC step: 2H angles + H slacks, G = [table rows; -s <= 0]."""
    rng = np.random.default_rng(seed + H)
    nx, ns = 2 * H, H
    D = sp.csr_matrix(np.eye(nx) - 2 * np.eye(nx, k=-2) + np.eye(nx, k=-4))
    P = sp.block_diag([2 * (D.T @ D) + 0.1 * sp.eye(nx), 2e-6 * sp.eye(ns)]).tocsc()
    q = np.concatenate([rng.standard_normal(nx), 1e3 * np.ones(ns)])
    J = sp.lil_matrix((H, nx))
    for s in range(H):
        J[s, 2 * s:2 * s + 2] = rng.standard_normal(2)
    G = sp.vstack([sp.hstack([J, -sp.eye(H)]), sp.hstack([sp.csr_matrix((H, nx)),
                                                          -sp.eye(H)])]).tocsc()
    return qpsolvers.Problem(P, q, G, np.concatenate([0.1 * np.ones(H), np.zeros(H)]))


@pytest.fixture(scope="module")
def qps():
    return {H: _step_like_qp(H) for H in (1, 2, 5)}


def test_qp_size_correct_and_wrong(qps):
    right = check_qp_size(lambda H: {"variables": 3 * H, "inequalities": 2 * H,
                                     "equalities": 0}, qps)
    assert right.solved, right.message
    # typical mistake: forgetting the slacks
    wrong = check_qp_size(lambda H: {"variables": 2 * H, "inequalities": H,
                                     "equalities": 0}, qps)
    assert not wrong.solved and "slack" in wrong.message
    assert not check_qp_size(lambda H: None, qps).solved
    assert not check_qp_size(lambda H: {"variables": 3 * H}, qps).solved
    assert not check_qp_size(lambda H: 1 / 0, qps).solved


def test_osqp_accuracy_correct_and_wrong(qps):
    pb = _step_like_qp(10)
    default = check_osqp_accuracy(pb, {"eps_abs": 1e-3, "eps_rel": 1e-3})
    assert not default.solved and "Hint" in default.message
    tight = check_osqp_accuracy(pb, {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 200000})
    assert tight.solved, tight.message
    bad = check_osqp_accuracy(pb, {"no_such_option": 1})
    assert not bad.solved
