"""Banded evaluation and the SQP's direct QP: math against a second method.

* ``BandedEvaluation.jt`` / ``band`` / ``stage_band`` against the sparse ``Evaluation``
  products and the problem's sparse curvature;
* the SQP's persistent Clarabel QP (fixed banded structure) against the same QP posed in
  cvxpy, and the equality-only Schur solve against Clarabel.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
import scipy.sparse as sp

from acmpc_lib.komo import TermKind
from acmpc_lib.solvers.banded import to_upper_banded
from acmpc_lib.solvers.sqp import _PIQPQP, _ClarabelQP, _equality_qp, _hessian_model
from acmpc_lib.tasks.oned import oned_problem
from acmpc_lib.tasks.sliding import TaskConfig, initial_guesses, table_task

COST, INEQ, EQ = TermKind.COST, TermKind.INEQ, TermKind.EQ


@pytest.fixture(scope="module")
def point():
    config = TaskConfig(T=15)
    problem = table_task(config)
    rng = np.random.default_rng(7)
    x = initial_guesses(config)["elbow_down"] + 0.05 * rng.normal(size=(15, 2))
    lam = rng.uniform(0.0, 1.0, problem.num_ineq)
    kappa = rng.normal(size=problem.num_eq)
    return problem, x, lam, kappa, rng


def test_banded_products_equal_the_sparse_ones(point):
    problem, x, lam, kappa, rng = point
    ev, bev = problem.evaluate(x), problem.evaluate_banded(x)
    u = problem.bandwidth
    np.testing.assert_array_equal(bev.r, ev.r)
    np.testing.assert_array_equal(bev.g, ev.g)
    grad = bev.jt({COST: 2 * bev.r, INEQ: lam, EQ: kappa})
    np.testing.assert_allclose(grad, ev.cost_gradient + ev.Jg.T @ lam + ev.Jh.T @ kappa,
                               rtol=1e-13, atol=1e-14)
    w = rng.uniform(0.5, 2.0, problem.num_residuals)
    H = (ev.Jr.T @ sp.diags(w) @ ev.Jr + ev.Jg.T @ sp.diags(lam) @ ev.Jg
         + problem.curvature(x, lam, kappa, cost_second_order=True))
    ab = bev.band({COST: w, INEQ: lam}, {COST: 2 * bev.r, INEQ: lam, EQ: kappa})
    np.testing.assert_allclose(ab, to_upper_banded(sp.csr_matrix(H), u), atol=1e-13)
    # uniform weights on affine terms take the cached unit-Gram path: still the same product
    for c in (2.0, 3.5):
        ab = bev.band({COST: np.full(problem.num_residuals, c), EQ: np.full(problem.num_eq, c)})
        ref = c * (ev.Jr.T @ ev.Jr + ev.Jh.T @ ev.Jh)
        np.testing.assert_allclose(ab, to_upper_banded(sp.csr_matrix(ref), u), atol=1e-13)
    # the per-stage blocks sum to the same curvature
    C = bev.stage_curvature({COST: 2 * bev.r, INEQ: lam, EQ: kappa})
    np.testing.assert_allclose(bev.stage_band(C), to_upper_banded(sp.csr_matrix(
        problem.curvature(x, lam, kappa, cost_second_order=True)), u), atol=1e-13)
    np.testing.assert_array_equal(bev.dense_jacobian(EQ), ev.Jh.toarray())


def _cvxpy_qp(P: np.ndarray, q, Jg, g, Jh, h):
    dx = cp.Variable(q.size)
    ineq, eq = Jg @ dx + g <= 0, Jh @ dx + h == 0
    cp.Problem(cp.Minimize(q @ dx + 0.5 * cp.quad_form(dx, cp.psd_wrap(P))),
               [ineq, eq]).solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12,
                                 tol_feas=1e-12)
    return dx.value, ineq.dual_value, eq.dual_value


@pytest.mark.parametrize("solver", [_ClarabelQP, _PIQPQP], ids=["clarabel", "piqp"])
def test_the_banded_qp_equals_the_cvxpy_qp(point, solver):
    """Same QP, two formulations: same optimal value, and the direct answer (Clarabel's or
    PIQP's) satisfies the QP's KKT conditions; a second solve after ``update`` at another
    point too (the fixed structure is reused correctly)."""
    problem, x, lam, kappa, rng = point
    qp = solver(problem)
    m = problem.num_ineq
    for xi in (x, x + 0.02 * rng.normal(size=x.shape)):
        bev, ev = problem.evaluate_banded(xi), problem.evaluate(xi)
        H, q, *_ = _hessian_model(problem, bev, True, lam, kappa, 1e-8, "clipped")
        dx, z, status = qp.solve(qp.p_data(H, 1e-6), q, qp.a_data(bev),
                                 -np.concatenate([bev.g, bev.h]))
        assert status == "Solved"
        P = _dense_from_band(H, 1e-6)
        P = P + np.triu(P, 1).T
        Jg, Jh = ev.Jg.toarray(), ev.Jh.toarray()
        dx_ref, _, _ = _cvxpy_qp(P, q, Jg, ev.g, Jh, ev.h)

        def objective(d, q=q, P=P):
            return q @ d + 0.5 * d @ P @ d

        assert objective(dx) == pytest.approx(objective(dx_ref), rel=1e-8)
        assert np.max(np.abs(P @ dx + q + Jg.T @ z[:m] + Jh.T @ z[m:])) < 1e-8
        assert np.max(Jg @ dx + ev.g) < 1e-9 and np.max(np.abs(Jh @ dx + ev.h)) < 1e-9
        assert np.min(z[:m]) > -1e-12
        assert np.max(np.abs(z[:m] * (Jg @ dx + ev.g))) < 1e-9


def _dense_from_band(ab: np.ndarray, shift: float) -> np.ndarray:
    u, N = ab.shape[0] - 1, ab.shape[1]
    M = np.zeros((N, N))
    for off in range(u + 1):
        idx = np.arange(off, N)
        M[idx - off, idx] = ab[u - off, off:]
    return M + shift * np.eye(N)


def test_schur_equality_qp_equals_clarabel():
    problem = oned_problem(T=30)
    x = np.linspace(0.0, 0.5, 30)[:, None]
    bev = problem.evaluate_banded(x)
    H, q, *_ = _hessian_model(problem, bev, False, np.zeros(0), np.zeros(2), 0.0, "auto")
    dx, kappa = _equality_qp(bev, H, 0.0, q)
    qp = _ClarabelQP(problem)
    dx_ref, z, status = qp.solve(qp.p_data(H, 0.0), q, qp.a_data(bev), -bev.h)
    assert status == "Solved"
    np.testing.assert_allclose(dx, dx_ref, atol=1e-7)
    np.testing.assert_allclose(kappa, z, rtol=1e-6)
    # and it satisfies its own KKT system to rounding
    P = _dense_from_band(H, 0.0)
    P = P + np.triu(P, 1).T
    Jh = bev.dense_jacobian(EQ)
    assert np.max(np.abs(P @ dx + q + Jh.T @ kappa)) < 1e-12
    assert np.max(np.abs(Jh @ dx + bev.h)) < 1e-12
