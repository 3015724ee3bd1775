"""KOMO core: every analytic derivative against finite differences, band structure, stages."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.komo import (
    AffineFeature,
    Difference,
    KOMOProblem,
    PointFeature,
    TermKind,
    cost,
    equality,
    inequality,
    position,
    velocity,
)
from acmpc_lib.komo.finite_differences import (
    numerical_derivative,
    numerical_hessian,
    numerical_jacobian,
)
from acmpc_lib.solvers.banded import bandwidth

RNG = np.random.default_rng(0)


def _arm_functions():
    """A planar two-link tip position p(q) (unit links) with analytic derivatives."""

    def fun(q):
        a, b = q[:, 0], q[:, 0] + q[:, 1]
        return np.stack([np.sin(a) + np.sin(b), -np.cos(a) - np.cos(b)], axis=1)

    def jac(q):
        a, b = q[:, 0], q[:, 0] + q[:, 1]
        J = np.empty((q.shape[0], 2, 2))
        J[:, 0, 0], J[:, 0, 1] = np.cos(a) + np.cos(b), np.cos(b)
        J[:, 1, 0], J[:, 1, 1] = np.sin(a) + np.sin(b), np.sin(b)
        return J

    def hess(q):
        a, b = q[:, 0], q[:, 0] + q[:, 1]
        H = np.empty((q.shape[0], 2, 2, 2))
        sa, sb, ca, cb = np.sin(a), np.sin(b), np.cos(a), np.cos(b)
        H[:, 0] = np.stack([np.stack([-sa - sb, -sb], -1), np.stack([-sb, -sb], -1)], -2)
        H[:, 1] = np.stack([np.stack([ca + cb, cb], -1), np.stack([cb, cb], -1)], -2)
        return H

    return fun, jac, hess


def _features(n: int = 2):
    fun, jac, hess = _arm_functions()
    A = RNG.normal(size=(3, 3 * n))
    return [
        Difference(0, n), Difference(1, n), Difference(2, n), Difference(3, n),
        AffineFeature(A, RNG.normal(size=3), order=2, n=n),
        PointFeature(fun, jac, hess=hess, n=2, dim=2, name="tip_analytic"),
        PointFeature(fun, jac, n=2, dim=2, name="tip_fd_hessian"),
    ]


@pytest.mark.parametrize("feature", _features(), ids=lambda f: f.name)
def test_feature_jacobian_and_hessian_match_finite_differences(feature):
    xs = RNG.normal(size=(4, feature.order + 1, feature.n))
    J = feature.jacobian(xs)
    assert J.shape == (4, feature.dim, feature.window_size)
    np.testing.assert_allclose(J, numerical_jacobian(feature, xs), atol=1e-7)
    w = RNG.normal(size=(4, feature.dim))
    H = feature.hessian(xs, w)
    assert H.shape == (4, feature.window_size, feature.window_size)
    np.testing.assert_allclose(H, numerical_hessian(feature, xs, w), atol=1e-6)


def test_point_feature_hessian_fallback_matches_analytic():
    fun, jac, hess = _arm_functions()
    exact = PointFeature(fun, jac, hess=hess, n=2, dim=2)
    fallback = PointFeature(fun, jac, n=2, dim=2)
    xs = RNG.normal(size=(5, 1, 2))
    w = RNG.normal(size=(5, 2))
    np.testing.assert_allclose(fallback.hessian(xs, w), exact.hessian(xs, w), atol=1e-6)


def _problem(k: int, T: int = 7, n: int = 2) -> KOMOProblem:
    fun, jac, hess = _arm_functions()
    tip = PointFeature(fun, jac, hess=hess, n=n, dim=2, name="tip")
    return KOMOProblem(T, RNG.normal(size=(k, n)), [
        cost("smooth", Difference(k, n), range(T), weight=2.0),
        cost("tip_cost", tip, range(T), weight=0.3, target=np.array([0.5, -1.0])),
        inequality("tip_height", tip, range(1, T), target=np.array([9.0, -1.2])),
        equality("final_position", position(n), T - 1, target=np.ones(n)),
        equality("final_velocity", velocity(n), T - 1),
    ])


@pytest.mark.parametrize("k", [1, 2, 3])
def test_stacked_jacobians_match_finite_differences(k):
    p = _problem(k)
    x = RNG.normal(size=(p.T, p.n))
    ev = p.evaluate(x)
    for attr, jac in (("r", ev.Jr), ("g", ev.Jg), ("h", ev.Jh)):
        num = numerical_derivative(lambda v, a=attr: getattr(p.evaluate(
            v.reshape(p.T, p.n), jacobians=False), a), x.ravel())
        np.testing.assert_allclose(jac.toarray(), num, atol=1e-7, err_msg=attr)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_band_structure_follows_k(k):
    n = 2
    p = _problem(k, T=9, n=n)
    ev = p.evaluate(RNG.normal(size=(p.T, n)))
    H = ev.gauss_newton_hessian().tocoo()
    assert bandwidth(H) <= (k + 1) * n - 1  # scalar half-bandwidth bound used by the solvers
    assert np.max(np.abs(H.row // n - H.col // n)) == k  # block half-bandwidth is exactly k
    for J in (ev.Jr, ev.Jg, ev.Jh):  # every row touches at most k+1 consecutive steps
        coo = J.tocoo()
        for row in np.unique(coo.row):
            steps = coo.col[coo.row == row] // n
            assert steps.max() - steps.min() <= k


@pytest.mark.parametrize("k", [1, 2, 3])
def test_stage_matches_evaluate(k):
    p = _problem(k)
    x = RNG.normal(size=(p.T, p.n))
    ev = p.evaluate(x)
    X = p.extended(x)
    cases = ((TermKind.COST, ev.r, ev.Jr, "r"), (TermKind.INEQ, ev.g, ev.Jg, "g"),
             (TermKind.EQ, ev.h, ev.Jh, "h"))
    for kind, vec, jac, attr in cases:
        for t in range(p.T):
            st = p.stage(t, X[t:t + k + 1])
            rows = np.concatenate([np.arange(b.start, b.stop) for b in p.row_blocks(kind)
                                   if b.t == t] or [np.zeros(0, int)])
            np.testing.assert_allclose(getattr(st, attr), vec[rows], atol=1e-12)
            # window columns of steps >= 0 equal the stacked Jacobian's columns
            steps = np.arange(t - k, t + 1)
            ok = steps >= 0
            cols = (steps[ok][:, None] * p.n + np.arange(p.n)).ravel()
            m = len(rows)
            Jst = getattr(st, "J" + attr).reshape(m, k + 1, p.n)[:, ok].reshape(m, ok.sum() * p.n)
            np.testing.assert_allclose(Jst, jac.toarray()[np.ix_(rows, cols)], atol=1e-12)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_curvature_is_the_hessian_of_the_lagrangian(k):
    p = _problem(k)
    x = RNG.normal(size=(p.T, p.n))
    lam = RNG.uniform(0.1, 1.0, p.num_ineq)
    kappa = RNG.normal(size=p.num_eq)

    def grad_lagrangian(v):
        ev = p.evaluate(v.reshape(p.T, p.n))
        return ev.cost_gradient + ev.Jg.T @ lam + ev.Jh.T @ kappa

    ev = p.evaluate(x)
    H = ev.gauss_newton_hessian() + p.curvature(x, lam, kappa, cost_second_order=True)
    np.testing.assert_allclose(H.toarray(), numerical_derivative(grad_lagrangian, x.ravel()),
                               atol=1e-6)
    # the per-stage curvature blocks add up to the same matrix
    X = p.extended(x)
    total = np.zeros((p.num_vars, p.num_vars))
    for t in range(p.T):
        st = p.stage(t, X[t:t + k + 1])
        ig = np.concatenate([np.arange(b.start, b.stop) for b in p.row_blocks("ineq") if b.t == t]
                            or [np.zeros(0, int)])
        ih = np.concatenate([np.arange(b.start, b.stop) for b in p.row_blocks("eq") if b.t == t]
                            or [np.zeros(0, int)])
        C = st.curvature(lam[ig], kappa[ih], cost_second_order=True)
        steps = np.arange(t - k, t + 1)
        cols = (steps[:, None] * p.n + np.arange(p.n)).ravel()
        ok = cols >= 0
        total[np.ix_(cols[ok], cols[ok])] += C[np.ix_(ok, ok)]
    np.testing.assert_allclose(total, p.curvature(x, lam, kappa, cost_second_order=True)
                               .toarray(), atol=1e-10)


@pytest.mark.parametrize("T", [1.7, 2.0, True, "3", 0, -4])
def test_T_must_be_a_positive_integer_not_rounded(T):
    """KOMOProblem(T=1.7) used to become T = 1 silently (issue 17)."""
    with pytest.raises(ProblemDefinitionError, match="positive integer"):
        KOMOProblem(T, np.zeros((2, 1)), [])


def test_numpy_integer_T_is_accepted():
    assert KOMOProblem(np.int64(4), np.zeros((2, 1)), []).T == 4
