"""The cost-to-go recursion (4.4) against brute-force solves (thesis 4.2, 5.1)."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.errors import NotPositiveDefiniteError, ProblemDefinitionError
from acmpc_lib.komo import (
    KOMOProblem,
    PointFeature,
    acceleration,
    cost,
    equality,
    inequality,
    position,
)
from acmpc_lib.komo.finite_differences import numerical_derivative
from acmpc_lib.mpc.cost_to_go import build_cost_to_go, fixed_lagrangian, stage_model
from acmpc_lib.solvers.plan import Plan, kkt_residuals
from tests.lq_reference import kkt_plan, random_lq_problem, remaining_optimum

NU = 40.0


def _rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)))
                 / max(1.0, float(np.max(np.abs(b)))))


def _on_set(ctg, t, z):
    """Project ``z`` onto ``A_t z = b_t`` (identity when unconstrained)."""
    A, b = ctg.separator_constraint(t)
    if A.shape[0] == 0:
        return z
    return z - np.linalg.pinv(A) @ (A @ z - b)


@pytest.fixture(scope="module", params=[1, 2, 3], ids=lambda k: f"k{k}")
def lq(request):
    problem = random_lq_problem(request.param, seed=request.param)
    return problem, kkt_plan(problem, nu=NU)


@pytest.mark.parametrize("mode", ["penalised", "fixed", "exact"])
def test_cost_to_go_equals_remaining_optimum(lq, mode):
    """J_t(z) is the optimal cost of the remaining LQ problem, every t, random z (1e-9)."""
    problem, plan = lq
    ctg = build_cost_to_go(problem, plan, mode=mode)
    rng = np.random.default_rng(7)
    for t in range(problem.T):
        for _ in range(2):
            z = _on_set(ctg, t, rng.normal(size=problem.k * problem.n))
            ref, y = remaining_optimum(problem, plan, t, z, mode=mode, nu=NU)
            assert abs(ctg.value(t, z) - ref) <= 1e-9 * max(1.0, abs(ref)), (t, mode)
            assert np.allclose(ctg.policy(t, z), y[0], atol=1e-9, rtol=1e-9), (t, mode)
    assert np.allclose(ctg.V[-1], 0) and np.allclose(ctg.v[-1], 0) and ctg.theta[-1] == 0


def test_full_cost_to_go_at_prefix_is_the_plan_cost(lq):
    """J_0(prefix) of the exact variant reproduces the direct optimum."""
    problem, plan = lq
    for mode in ("penalised", "exact"):
        ctg = build_cost_to_go(problem, plan, mode=mode)
        assert abs(ctg.value(0, problem.prefix) - plan.cost) <= 1e-9 * max(1, plan.cost)


def test_recursion_matches_dense_parametric_penalised(lq):
    problem, plan = lq
    rec = build_cost_to_go(problem, plan, mode="penalised", method="recursion")
    den = build_cost_to_go(problem, plan, mode="penalised", method="dense")
    assert _rel(rec.V, den.V) < 1e-9 and _rel(rec.v, den.v) < 1e-9
    assert _rel(rec.theta, den.theta) < 1e-9
    assert _rel(rec.K, den.K) < 1e-9 and _rel(rec.kff, den.kff) < 1e-9
    for name in ("D", "C", "E", "d", "e", "c"):
        assert _rel(getattr(rec, name), getattr(den, name)) < 1e-9, name


def _augmented_stage_value(problem, plan, t, w, nu):
    """Brute force: the actual per-step fixed augmented Lagrangian on the window ``w``."""
    st = problem.stage(t, np.asarray(w).reshape(problem.k + 1, problem.n))
    kap = np.concatenate([plan.multipliers(name)[list(problem.term(name).times).index(t)]
                          for name, _, _ in st.h_rows] or [np.zeros(0)])
    return float(st.r @ st.r + kap @ st.h + nu * st.h @ st.h)


def test_every_block_against_the_one_step_problem(lq):
    """D, C, E, d, e, c by finite differences of the actual one-step objective; V by a dense
    solve of the one-step problem."""
    problem, plan = lq
    k, n = problem.k, problem.n
    kn = k * n
    ctg = build_cost_to_go(problem, plan, mode="penalised")
    for t in (0, problem.T // 2, problem.T - 1):
        def q(w, t=t):
            return (_augmented_stage_value(problem, plan, t, w, NU)
                    + ctg.value(t + 1, np.asarray(w)[n:]))

        w0 = np.zeros((k + 1) * n)
        grad = numerical_derivative(q, w0, eps=1e-3).ravel()
        hess = numerical_derivative(
            lambda w, q=q: numerical_derivative(q, w, eps=1e-3).ravel(), w0, eps=1e-3)
        M = 0.5 * (hess + hess.T) / 2.0
        assert _rel(ctg.D[t], M[:kn, :kn]) < 1e-6
        assert _rel(ctg.C[t], M[:kn, kn:]) < 1e-6
        assert _rel(ctg.E[t], M[kn:, kn:]) < 1e-6
        assert _rel(ctg.d[t], grad[:kn] / 2) < 1e-6
        assert _rel(ctg.e[t], grad[kn:] / 2) < 1e-6
        assert abs(ctg.c[t] - q(w0)) < 1e-9 * max(1, abs(q(w0)))
        # the minimiser of the one-step problem, solved densely with the FD Hessian
        z = np.random.default_rng(t).normal(size=kn)
        Hx, gx = hess[kn:, kn:], (hess @ np.concatenate([z, np.zeros(n)]) + grad)[kn:]
        x_best = np.linalg.solve(Hx, -gx)
        assert np.allclose(ctg.policy(t, z), x_best, atol=1e-6)
        assert abs(ctg.value(t, z) - q(np.concatenate([z, ctg.policy(t, z)]))) < 1e-9 * max(
            1, abs(ctg.value(t, z)))


def test_penalised_approaches_exact_monotonically():
    problem = random_lq_problem(2, seed=11)
    plan = kkt_plan(problem)
    exact = build_cost_to_go(problem, plan, mode="exact")
    rng = np.random.default_rng(3)
    zs = {t: [_on_set(exact, t, rng.normal(size=4)) for _ in range(3)]
          for t in range(problem.T)}
    errors = []
    nus = 10.0 ** np.arange(0, 7)
    for nu in nus:
        pen = build_cost_to_go(problem, plan, mode="penalised", nu=nu)
        errors.append(max(abs(pen.value(t, z) - exact.value(t, z))
                          for t in zs for z in zs[t]))
    errors = np.array(errors)
    assert np.all(np.diff(errors) < 0), errors
    # O(1/nu): the error times nu stays bounded once nu is large
    scaled = errors * nus
    assert scaled[-1] < 2.0 * scaled[-3], scaled
    assert errors[-1] < 1e-4 * errors[0]


def _no_cost_on_last_step(T: int = 6) -> KOMOProblem:
    terms = [cost("acceleration", acceleration(1), range(T - 1)),
             equality("final_position", position(1), T - 1, target=np.array([1.0]))]
    return KOMOProblem(T, np.zeros((2, 1)), terms)


def test_singular_E_raises_naming_t():
    problem = _no_cost_on_last_step()
    plan = kkt_plan(problem, nu=10.0)
    with pytest.raises(NotPositiveDefiniteError) as info:
        build_cost_to_go(problem, plan, mode="fixed")
    assert info.value.time_step == problem.T - 1
    assert "penalised" in str(info.value)
    ctg = build_cost_to_go(problem, plan, mode="penalised")  # the penalty adds curvature
    assert np.all(np.linalg.eigvalsh(ctg.E) > 0)


def test_missing_penalty_is_a_clear_error():
    problem = random_lq_problem(2)
    plan = kkt_plan(problem)  # nu = None
    with pytest.raises(ProblemDefinitionError, match="nu"):
        build_cost_to_go(problem, plan, mode="penalised")
    build_cost_to_go(problem, plan, mode="penalised", nu=5.0)
    build_cost_to_go(problem, plan, mode="exact")  # needs no penalty


def _circle_problem(with_hessian: bool) -> tuple[KOMOProblem, Plan]:
    """Nonlinear equality ||x||^2 = 1 and inequality x_0 x_1 <= 0.1, n = 2, k = 2."""
    def circ(q):
        return (q ** 2).sum(axis=1, keepdims=True) - 1.0

    def circ_jac(q):
        return 2.0 * q[:, None, :]

    def circ_hess(q):
        return np.broadcast_to(2.0 * np.eye(2), (q.shape[0], 1, 2, 2))

    def prod(q):
        return (q[:, 0] * q[:, 1])[:, None] - 0.1

    def prod_jac(q):
        return np.stack([q[:, 1], q[:, 0]], axis=1)[:, None, :]

    def prod_hess(q):
        return np.broadcast_to(np.array([[0.0, 1.0], [1.0, 0.0]]), (q.shape[0], 1, 2, 2))

    h = PointFeature(circ, circ_jac, n=2, dim=1, hess=circ_hess if with_hessian else None)
    g = PointFeature(prod, prod_jac, n=2, dim=1, hess=prod_hess if with_hessian else None)
    T = 4
    terms = [cost("acceleration", acceleration(2), range(T)),
             equality("circle", h, range(T), scale=1.5),
             inequality("product", g, range(T))]
    problem = KOMOProblem(T, np.array([[1.0, 0.0], [0.9, 0.2]]), terms)
    rng = np.random.default_rng(5)
    x = rng.normal(size=(T, 2))
    lam = np.array([0.7, 0.0, 0.3, 0.0])  # a mix of active and inactive multipliers
    kappa = rng.normal(size=T)
    plan = Plan(problem, x, lam, kappa, problem.cost(x), kkt_residuals(problem, x, lam, kappa),
                "test", mu=3.0, nu=2.0)
    return problem, plan


def test_stage_hessian_fd_fallback_matches_analytic_and_the_true_lagrangian():
    pa, plan_a = _circle_problem(True)
    pf, plan_f = _circle_problem(False)
    for t in range(pa.T):
        ma = stage_model(pa, plan_a, t, mu=3.0, nu=2.0)
        mf = stage_model(pf, plan_f, t, mu=3.0, nu=2.0)
        assert _rel(mf.hessian, ma.hessian) < 1e-6
        assert np.allclose(mf.gradient, ma.gradient) and np.isclose(mf.value, ma.value)

        # the true fixed augmented Lagrangian with the indicator frozen at the plan
        def lagr(w, t=t, ma=ma):
            st = pa.stage(t, w.reshape(3, 2))
            Ig = np.where(ma.active, st.g, 0.0)
            return float(st.r @ st.r + plan_a.lam[t] * st.g[0] + plan_a.kappa[t] * st.h[0]
                         + 3.0 * Ig @ Ig + 2.0 * st.h @ st.h)

        w0 = ma.center.ravel()
        assert np.isclose(lagr(w0), ma.value)
        w1 = w0 + 0.1 * np.random.default_rng(t).normal(size=w0.size)
        assert np.isclose(fixed_lagrangian(pa, plan_a, t, w1, mu=3.0, nu=2.0), lagr(w1))
        assert np.allclose(numerical_derivative(lagr, w0).ravel(), ma.gradient, atol=1e-6)
        hess = numerical_derivative(lambda w, f=lagr: numerical_derivative(f, w, 1e-4).ravel(),
                                    w0, 1e-4)
        assert _rel(ma.hessian, 0.5 * (hess + hess.T)) < 1e-5


def test_indicator_follows_the_thesis_rule():
    problem, plan = _circle_problem(True)
    for t in range(problem.T):
        m = stage_model(problem, plan, t, mu=3.0, nu=2.0)
        g = problem.stage(t, problem.window(plan.x, t)).g
        assert m.active[0] == (plan.lam[t] > 0 or g[0] >= 0)


def test_factor_reproduces_the_cost_to_go_even_when_V_is_singular():
    problem = random_lq_problem(2, seed=4)
    plan = kkt_plan(problem, nu=NU)
    rng = np.random.default_rng(0)
    for mode in ("penalised", "fixed"):
        ctg = build_cost_to_go(problem, plan, mode=mode)
        for t in range(problem.T + 1):
            f = ctg.factor(t)
            z = rng.normal(size=4)
            assert abs(f.value(z) - ctg.value(t, z)) < 1e-9 * max(1, abs(ctg.value(t, z)))
    assert ctg.factor(problem.T).L.shape[0] == 0  # V_T = 0 has no square-root rows


# --------------------------------------------------------------------------- sliding task
@pytest.fixture(scope="module")
def sliding():
    """The sliding task (5.5) with the pull-to-table cost: V_t is indefinite before contact."""
    from acmpc_lib.tasks.sliding import TaskConfig, generate_trajectory

    res = generate_trajectory(TaskConfig(xi=0.1))
    return res.problem, res.plan, build_cost_to_go(res.problem, res.plan)


def _projected_steps(ctg) -> list[int]:
    return [t for t in range(ctg.T + 1) if ctg.eigvals(t)[0] < 0]


def test_recentred_projection_keeps_value_and_gradient_at_the_plan(sliding):
    """J'_t = J_t + (z - z*)^T (V' - V) (z - z*) with V' the PSD projection of V_t."""
    _, _, ctg = sliding
    steps = _projected_steps(ctg)
    assert steps, "the sliding task must have an indefinite V_t (the table's curvature)"
    clipped, worst = ctg.psd_clipped()
    assert worst == pytest.approx(min(ctg.eigvals(t)[0] for t in steps))
    rng = np.random.default_rng(3)
    for t in range(ctg.T + 1):
        z0 = ctg.z_plan[t]
        lam, Q = np.linalg.eigh(ctg.V[t])
        delta = (Q * np.maximum(-lam, 0.0)) @ Q.T  # V' - V, computed independently
        assert np.linalg.eigvalsh(clipped.V[t])[0] >= -1e-12 * max(1.0, abs(lam).max())
        assert _rel(clipped.V[t], ctg.V[t] + delta) < 1e-12
        # value and gradient 2 V z + 2 v at the plan's separator are unchanged
        assert clipped.value(t, z0) == pytest.approx(ctg.value(t, z0), rel=1e-12, abs=1e-14)
        g_old = 2 * ctg.V[t] @ z0 + 2 * ctg.v[t]
        g_new = 2 * clipped.V[t] @ z0 + 2 * clipped.v[t]
        assert np.max(np.abs(g_new - g_old)) < 1e-12 * max(1.0, np.abs(g_old).max())
        z = z0 + rng.normal(scale=0.1, size=z0.size)
        dz = z - z0
        assert clipped.value(t, z) == pytest.approx(ctg.value(t, z) + dz @ delta @ dz,
                                                    rel=1e-10, abs=1e-13)
        # factor(project=True) is the same function (also its gradient, by differences)
        fac = ctg.factor(t, project=True)
        assert fac.value(z) == pytest.approx(clipped.value(t, z), rel=1e-9, abs=1e-12)
        g_fac = numerical_derivative(lambda y, f=fac: np.array([f.value(y)]), z0, 1e-5)[0]
        assert np.max(np.abs(g_fac - g_old)) < 1e-7 * max(1.0, np.abs(g_old).max())
    # without re-centring (V' with the old v, theta) the gradient at the plan would move
    t = steps[0]
    lam, Q = np.linalg.eigh(ctg.V[t])
    naive_shift = 2 * ((Q * np.maximum(-lam, 0.0)) @ Q.T) @ ctg.z_plan[t]
    assert np.max(np.abs(naive_shift)) > 1e-6
    with pytest.raises(NotPositiveDefiniteError):
        ctg.factor(t)


def test_recentred_projection_needs_a_centre(sliding):
    import dataclasses

    _, _, ctg = sliding
    bare = dataclasses.replace(ctg, z_plan=None)
    t = _projected_steps(ctg)[0]
    with pytest.raises(ProblemDefinitionError, match="re-centre"):
        bare.factor(t, project=True)
    V, v, theta, _ = bare.projected(t, center=ctg.z_plan[t])
    assert np.allclose(V, ctg.psd_clipped()[0].V[t])


@pytest.mark.parametrize("H", [1, 2, 3, 5])
def test_step_qp_gradient_at_the_plan_is_zero_with_the_projected_terminal_cost(sliding, H):
    """The H-step problem sum_s L_s(window_s) + J'_{t+H}(z_{t+H}) over y = x_{t:t+H-1}:
    its gradient at the plan vanishes (the plan is a KKT point of the step QP), for every
    step whose terminal cost J_{t+H} had to be projected."""
    problem, plan, ctg = sliding
    k, n, T = problem.k, problem.n, problem.T
    clipped, _ = ctg.psd_clipped()
    models = [stage_model(problem, plan, s, mu=plan.mu, nu=plan.nu) for s in range(T)]
    projected = [tau for tau in _projected_steps(ctg) if tau - H >= 0]
    assert projected
    for tau in projected:
        t = tau - H
        grads = {}
        for name, c2g in (("recentred", clipped), ("raw", ctg)):
            g_ext = np.zeros((T + k) * n)  # gradient over the extended trajectory
            for s in range(t, tau):
                g_ext[s * n:(s + k + 1) * n] += models[s].gradient
            z0 = c2g.z_plan[tau]
            g_ext[tau * n:(tau + k) * n] += 2 * c2g.V[tau] @ z0 + 2 * c2g.v[tau]
            grads[name] = g_ext[(t + k) * n:(tau + k) * n]  # the decision variables y
        scale = max(1.0, float(np.abs(models[t].gradient).max()))
        assert np.max(np.abs(grads["recentred"])) < 1e-7 * scale, (t, H)
        assert np.allclose(grads["recentred"], grads["raw"], rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("t", [0, 3, 6, 12, 30, 45, 49])
def test_sliding_stage_hessian_is_the_fd_hessian_of_the_fixed_lagrangian(sliding, t):
    """The stage model's Hessian includes the cost's second-order term 2 xi D_c grad^2 D_c:
    it matches central differences of the actual fixed augmented Lagrangian, while the
    Gauss-Newton variant misses the pull-to-table curvature."""
    problem, plan, _ = sliding
    exact = stage_model(problem, plan, t, mu=plan.mu, nu=plan.nu)
    gn = stage_model(problem, plan, t, mu=plan.mu, nu=plan.nu, cost_second_order=False)
    w0 = exact.center.ravel()

    def lagr(w):
        return np.array([fixed_lagrangian(problem, plan, t, w, mu=plan.mu, nu=plan.nu)])

    assert lagr(w0)[0] == pytest.approx(exact.value, rel=1e-12, abs=1e-15)
    grad = numerical_derivative(lagr, w0, 1e-6)[0]
    assert np.max(np.abs(grad - exact.gradient)) < 1e-7 * max(1.0, np.abs(grad).max())
    hess = numerical_derivative(lambda w: numerical_derivative(lagr, w, 1e-4)[0], w0, 1e-4)
    hess = 0.5 * (hess + hess.T)
    err = np.max(np.abs(exact.hessian - hess))
    gap = np.max(np.abs(gn.hessian - exact.hessian))
    assert err < 1e-5 * max(1.0, np.abs(hess).max()), (t, err)
    # off the table (D_c != 0) the term the test is about is really there; on it, it is 0
    d_c = float(plan_distance(problem, plan, t))
    if abs(d_c) > 1e-4:
        assert gap > 100 * err, (t, gap, err)
    else:
        assert gap < 1e-6 * max(1.0, np.abs(hess).max()), (t, gap)


def plan_distance(problem, plan, t) -> float:
    """The pull-to-table residual's D_c at x*_t [m] (its residual is sqrt(xi) D_c)."""
    st = problem.stage(t, problem.window(plan.x, t))
    (a, b), = [(a, b) for name, a, b in st.r_rows if name == "pull_to_table"]
    return float(st.r[a:b][0] / np.sqrt(problem.term("pull_to_table").weight))
