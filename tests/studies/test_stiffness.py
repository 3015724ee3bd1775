"""Tests of acmpc_lib.studies.stiffness: gains, impedance, Cartesian mapping, error dynamics."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.komo.finite_differences import numerical_derivative
from acmpc_lib.studies.stiffness import (
    cartesian_stiffness,
    closed_loop_matrices,
    cost_to_go_eigenvalues,
    error_gains,
    feedback_gain,
    impedance_from_gain,
    impedance_from_seam,
    impedance_from_torque_map,
    policy_gain,
    stiffness_ellipse,
    transition_products,
)

TAU = 0.01


@pytest.fixture(scope="module")
def oned_ctg():
    from acmpc_lib.mpc.cost_to_go import build_cost_to_go
    from acmpc_lib.solvers.sqp import solve_sqp
    from acmpc_lib.tasks.oned import oned_problem

    problem = oned_problem(T=20, k=2, target=1.0)
    plan = solve_sqp(problem)
    return problem, plan, build_cost_to_go(problem, plan, mode="penalised", nu=1e3)


def _brute_force_step(problem, ctg, t):
    """H = 1 step by a Newton step on the *true* stage cost + J_{t+1}, all derivatives
    numerical (exact for this quadratic objective), independent of the E_t, C_t blocks."""
    k, n = problem.k, problem.n

    def objective(prefix, x_t):
        window = np.vstack([prefix, x_t[None]])
        st = problem.stage(t, window)
        return float(st.r @ st.r) + ctg.value(t + 1, window[1:])

    def step(prefix):
        x0 = np.zeros(n)
        grad = numerical_derivative(lambda x: np.array([objective(prefix, x)]), x0, 1e-3)[0]
        hess = numerical_derivative(
            lambda x: numerical_derivative(lambda y: np.array([objective(prefix, y)]), x,
                                           1e-3)[0], x0, 1e-3)
        return x0 - np.linalg.solve(0.5 * (hess + hess.T), grad)

    assert k == 2
    return step


@pytest.mark.parametrize("t", [0, 5, 12, 17])
def test_fd_gain_of_brute_force_step_matches_policy_gain(oned_ctg, t):
    problem, plan, ctg = oned_ctg
    X = problem.extended(plan.x)
    prefix = X[t:t + problem.k]
    fg = feedback_gain(_brute_force_step(problem, ctg, t), prefix, t=t, eps=1e-3)
    K = policy_gain(ctg, t)
    assert fg.K.shape == (problem.n, problem.k * problem.n)
    np.testing.assert_allclose(fg.K, K, rtol=1e-5, atol=1e-6 * np.abs(K).max())
    assert fg.kink < 1e-4 * np.abs(K).max()  # a smooth (affine) step has no kink


def test_feedback_gain_reports_a_kink():
    # x_t = max(0, z_1) is not differentiable at z_1 = 0
    fg = feedback_gain(lambda p: np.array([max(0.0, p[1, 0])]), np.zeros((2, 1)), eps=1e-4)
    assert fg.kink == pytest.approx(1.0)
    np.testing.assert_allclose(fg.K, [[0.0, 0.5]])


def test_eigenvalues_match_quadratic_form(oned_ctg):
    _, _, ctg = oned_ctg
    ev = cost_to_go_eigenvalues(ctg)
    rng = np.random.default_rng(0)
    for t in (0, 10, ctg.T - 1):
        z = rng.normal(size=ev.shape[1])
        quad = ctg.value(t, z) - 2 * ctg.v[t] @ z - ctg.theta[t]  # z^T V z
        assert ev[t, 0] * (z @ z) - 1e-9 <= quad <= ev[t, -1] * (z @ z) + 1e-9


# --------------------------------------------------------------------------- impedance
def _torque_rule(arm):
    """A stand-in transcription: inverse dynamics with backward differences at x_{t-1}."""
    def tau(window):
        ddq = (window[2] - 2 * window[1] + window[0]) / TAU**2
        dq = (window[2] - window[1]) / TAU
        return arm.inverse_dynamics(window[1], dq, ddq)
    return tau


def _prefix(q, dq):
    return np.array([q - TAU * dq, q])


def test_impedance_chain_rule_matches_direct_differences():
    arm = TwoLinkArm()
    rng = np.random.default_rng(1)
    K = rng.normal(scale=0.5, size=(2, 4))
    q0, dq0 = np.array([0.4, 0.7]), np.array([-1.0, 0.5])
    z0 = _prefix(q0, dq0)
    x0 = np.array([0.39, 0.71])
    tau = _torque_rule(arm)

    def torque(q, dq):
        z = _prefix(q, dq)
        x = x0 + K @ (z - z0).ravel()
        return tau(np.vstack([z, x[None]]))

    direct = impedance_from_torque_map(torque, q0, dq0)
    chain = impedance_from_gain(K, tau, _prefix, q0, dq0, x0)
    np.testing.assert_allclose(chain.stiffness, direct.stiffness, rtol=1e-5, atol=1e-2)
    np.testing.assert_allclose(chain.damping, direct.damping, rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose(chain.torque, direct.torque)


def test_seam_impedance_is_the_state_law_with_the_previous_position_from_the_velocity():
    """The seam's law u = U(q, dq, S(x_{t-2}, q)): K_q = -(du/dx_{t-1} + du/dx_{t-2}) and
    D_q = tau du/dx_{t-2} - du/d(dq) are exactly the derivatives of
    u(q, dq) = U(q, dq, S(q - tau dq, q)); in free motion the seam's torque derivatives are
    about 2 M/tau^2 (x_t), -2 M/tau^2 (q) and -2 M/tau (dq)."""
    from acmpc_lib.arm.seam import ZeroOrderHoldSeam
    from acmpc_lib.studies.stiffness import seam_torque_jacobians

    arm = TwoLinkArm()
    seam = ZeroOrderHoldSeam(arm, None, tau=TAU, mode="exact").setup()
    rng = np.random.default_rng(2)
    K = rng.normal(scale=0.5, size=(2, 4))
    q0, dq0 = np.array([0.4, 0.7]), np.array([-1.0, 0.5])
    p0 = q0 - TAU * dq0 + np.array([2e-4, -1e-4])  # a previous sample, not the backward one
    z0 = np.stack([p0, q0])
    x0 = np.array([0.39, 0.71])

    def torque(q, dq):
        z = np.stack([p0 + (q - q0) - TAU * (dq - dq0), q])
        return seam.torque(q, dq, x0 + K @ (z - z0).ravel())

    direct = impedance_from_torque_map(torque, q0, dq0, eps=1e-6)
    imp, law = impedance_from_seam(K, seam, z0, dq0, x0, TAU)
    np.testing.assert_allclose(imp.stiffness, direct.stiffness, rtol=1e-4, atol=1.0)
    np.testing.assert_allclose(imp.damping, direct.damping, rtol=1e-4, atol=1e-2)
    np.testing.assert_allclose(imp.torque, direct.torque, atol=1e-6)
    np.testing.assert_allclose(imp.stiffness, -(law.current + law.previous))
    np.testing.assert_allclose(imp.damping, TAU * law.previous - law.velocity)
    _, U_q, U_dq, U_x, U_v = seam_torque_jacobians(seam, q0, dq0, x0)
    assert not np.any(U_v)  # the exact seam has no velocity target
    M = arm.mass_matrix(q0)
    np.testing.assert_allclose(U_x, 2 * M / TAU**2, rtol=0.05, atol=0.05 * np.abs(U_x).max())
    np.testing.assert_allclose(U_q, -2 * M / TAU**2, rtol=0.05, atol=0.05 * np.abs(U_q).max())
    np.testing.assert_allclose(U_dq, -2 * M / TAU, rtol=0.05, atol=0.05 * np.abs(U_dq).max())


def _smooth_law(seam, K, K_after, p0, q0, dq0, x0, xa0):
    """The smooth seam's law as the controller runs it: the prefix from the previous
    measurement (step 0) and the current one (step 1), x_t and x_{t+1} affine in the prefix,
    the central-difference velocity target, the seam's torque with its weight after the
    first period."""
    z0 = np.stack([p0, q0])

    def torque(q, dq):
        seam.reset()
        seam.prefix(0, p0 + (q - q0) - TAU * (dq - dq0), np.zeros(2))
        z = seam.prefix(1, q, dq)
        x = x0 + K @ (z - z0).ravel()
        xa = xa0 + K_after @ (z - z0).ravel()
        return seam.torque(q, dq, x, v_next=seam.reference_velocity(q, x, xa))

    return torque


def test_smooth_seam_impedance_is_the_composed_law_with_the_predictions_velocity():
    """The default seam: u = U(q, dq, x_t, v_t), v_t = (x_{t+1} - q) / (2 tau) with x_{t+1}
    depending on the prefix through its own gain; impedance_from_seam must be the derivative
    of the whole composed law, and the free-motion partials the double integrator's
    M / (2 tau^2 D), b M / (tau D), -(1/2 + b) M / (tau D) (b = beta^2, D = b + 1/4)."""
    from acmpc_lib.arm.seam import ZeroOrderHoldSeam
    from acmpc_lib.studies.stiffness import seam_torque_jacobians

    arm = TwoLinkArm()
    seam = ZeroOrderHoldSeam(arm, None, tau=TAU).setup()
    assert seam.mode == "smooth"
    rng = np.random.default_rng(2)
    K, K_after = rng.normal(scale=0.5, size=(2, 4)), rng.normal(scale=0.5, size=(2, 4))
    q0, dq0 = np.array([0.4, 0.7]), np.array([-1.0, 0.5])
    p0 = q0 - TAU * dq0 + np.array([2e-4, -1e-4])
    z0 = np.stack([p0, q0])
    x0, xa0 = np.array([0.39, 0.71]), np.array([0.385, 0.713])
    direct = impedance_from_torque_map(_smooth_law(seam, K, K_after, p0, q0, dq0, x0, xa0),
                                       q0, dq0, eps=1e-5)
    imp, law = impedance_from_seam(K, seam, z0, dq0, x0, TAU, K_after=K_after, x_after=xa0)
    np.testing.assert_allclose(imp.stiffness, direct.stiffness,
                               atol=1e-5 * np.abs(direct.stiffness).max())
    np.testing.assert_allclose(imp.damping, direct.damping,
                               atol=1e-5 * np.abs(direct.damping).max())
    np.testing.assert_allclose(imp.torque, direct.torque, atol=1e-9)
    np.testing.assert_allclose(imp.stiffness, -(law.current + law.previous))
    np.testing.assert_allclose(imp.damping, TAU * law.previous - law.velocity)
    # the prediction matters: without x_{t+1} (the seam's mean-velocity default) the law differs
    imp_mean, _ = impedance_from_seam(K, seam, z0, dq0, x0, TAU)
    assert np.abs(imp_mean.stiffness - imp.stiffness).max() > 0.1 * np.abs(imp.stiffness).max()
    _, U_q, U_dq, U_x, U_v = seam_torque_jacobians(seam, q0, dq0, x0, (xa0 - q0) / (2 * TAU))
    M, b = arm.mass_matrix(q0), seam.weight**2
    D = b + 0.25
    for got, want in ((U_x, M / (2 * TAU**2 * D)), (U_q, -M / (2 * TAU**2 * D)),
                      (U_v, b * M / (TAU * D)), (U_dq, -(0.5 + b) * M / (TAU * D))):
        np.testing.assert_allclose(got, want, atol=0.05 * np.abs(want).max())


@pytest.mark.parametrize("H", [1, 2])
def test_mpc_stiffness_along_plan_is_the_closed_loop_controllers_law(H):
    """mpc_stiffness_along_plan linearises what ACMPCController.make_step runs: the measured
    prefix, the QP's x_t and its prediction x_{t+1} (H = 1: x_t plus the plan's increment),
    the smooth seam's torque. Compared with central differences of make_step itself."""
    from acmpc_lib.controllers.acmpc_controller import ACMPCController
    from acmpc_lib.mpc import ACMPC, MPCConfig
    from acmpc_lib.studies.scenarios import planned_task
    from acmpc_lib.studies.stiffness import mpc_stiffness_along_plan

    P = planned_task(0.025)
    cfg = P.task.config
    mpc = ACMPC(P.plan, P.cost_to_go, MPCConfig(H=H, rho=1.0, backend="clarabel")).setup()
    ctrl = ACMPCController(mpc, cfg.arm, cfg.tau)
    assert ctrl.seam.mode == "smooth"
    ext = P.problem.extended(P.plan.x)
    t = 3
    pt = mpc_stiffness_along_plan(mpc, cfg.arm, cfg.tau, [t], seam=ctrl.seam)[0]
    q0 = ext[t + 1]
    dq0 = (ext[t + 1] - ext[t]) / cfg.tau

    def torque(q, dq):
        ctrl.reset()
        ctrl.seam.prefix(t - 1, q - cfg.tau * dq, np.zeros(2))   # the previous measurement
        return ctrl.make_step(t, q, dq)

    direct = impedance_from_torque_map(torque, q0, dq0, eps=1e-5)
    np.testing.assert_allclose(pt.joint.torque, direct.torque, atol=1e-3)
    np.testing.assert_allclose(pt.joint.stiffness, direct.stiffness,
                               atol=1e-3 * np.abs(direct.stiffness).max())
    np.testing.assert_allclose(pt.joint.damping, direct.damping,
                               atol=1e-3 * np.abs(direct.damping).max())
    if H == 1:  # x_{t+1} = x_t + plan increment: the prediction's gain is the step's
        np.testing.assert_allclose(pt.gain_after.K, pt.gain.K)


def test_pd_law_impedance_is_its_gains():
    Kp, Kd = np.array([[900.0, 10.0], [0.0, 400.0]]), np.diag([60.0, 30.0])
    qr, dqr = np.array([0.2, 0.3]), np.array([0.1, -0.2])
    imp = impedance_from_torque_map(lambda q, dq: Kp @ (qr - q) + Kd @ (dqr - dq), qr, dqr)
    np.testing.assert_allclose(imp.stiffness, Kp, atol=1e-6)
    np.testing.assert_allclose(imp.damping, Kd, atol=1e-6)


# --------------------------------------------------------------------------- Cartesian
@pytest.mark.parametrize("q", [[0.3, 0.9], [-1.0, 1.4], [1.2, -0.6]])
def test_cartesian_stiffness_against_kinematics_differences(q):
    arm = TwoLinkArm()
    q = np.array(q)
    rng = np.random.default_rng(2)
    A = rng.normal(size=(2, 2))
    K_q = A @ A.T + np.diag([200.0, 50.0]) + np.array([[0.0, 30.0], [-5.0, 0.0]])
    K_x = cartesian_stiffness(K_q, arm.jacobian(q))
    J_fd = numerical_derivative(arm.forward_kinematics, q)
    # virtual work: J^T (K_x J dq) = K_q dq for every joint displacement
    np.testing.assert_allclose(J_fd.T @ K_x @ J_fd, K_q, rtol=1e-6, atol=1e-6)
    # a small Cartesian displacement meets the force -K_x dp
    dq = 1e-6 * rng.normal(size=2)
    dp = arm.forward_kinematics(q + dq) - arm.forward_kinematics(q - dq)
    np.testing.assert_allclose(J_fd.T @ (K_x @ dp), K_q @ (2 * dq), rtol=1e-4)


def test_singular_jacobian_is_a_clear_error():
    arm = TwoLinkArm()
    with pytest.raises(ProblemDefinitionError, match="singular"):
        cartesian_stiffness(np.eye(2), arm.jacobian(np.array([0.5, 0.0])), time_step=3)


def test_ellipse_outline_and_axes():
    K_x = np.array([[3000.0, 400.0], [400.0, 1000.0]])
    e = stiffness_ellipse(K_x, np.array([0.1, -0.6]))
    lam, _ = np.linalg.eigh(K_x)
    np.testing.assert_allclose(e.eigenvalues, lam)
    assert e.asymmetry == pytest.approx(0.0)
    pts = e.outline(scale=1e-5) - e.center
    local = pts @ e.directions  # coordinates along the eigenvectors
    radii = 1e-5 * lam
    np.testing.assert_allclose((local[:, 0] / radii[0]) ** 2 + (local[:, 1] / radii[1]) ** 2,
                               1.0, rtol=1e-9)
    np.testing.assert_allclose(K_x @ e.stiffest_direction, lam[1] * e.stiffest_direction)


# --------------------------------------------------------------------------- error dynamics
def test_transition_products_vs_direct_linear_simulation():
    rng = np.random.default_rng(3)
    N, n, k = 12, 2, 2
    K = rng.normal(scale=0.7, size=(N, n, k * n))
    Phi = transition_products(closed_loop_matrices(K))
    e0 = rng.normal(size=(k, n))
    window = [row for row in e0]
    for j in range(N):
        z = np.concatenate(window[-k:])
        window.append(K[j] @ z)
        np.testing.assert_allclose(Phi[j + 1] @ e0.ravel(), np.concatenate(window[-k:]),
                                   rtol=1e-12, atol=1e-12)
    g = error_gains(Phi, n)
    assert g.separator[0] == pytest.approx(1.0)
    for _ in range(20):
        e = rng.normal(size=k * n)
        assert np.linalg.norm(Phi[-1] @ e) <= g.separator[-1] * np.linalg.norm(e) * (1 + 1e-12)
    assert np.linalg.norm(Phi[-1] @ g.worst_direction) == pytest.approx(g.separator[-1])
    assert np.all(g.position <= g.separator * (1 + 1e-12))


def test_transition_products_predict_policy_shooting(oned_ctg):
    """Forward shooting with the (affine) policy from a perturbed prefix: the deviation
    from the nominal shooting is exactly Phi times the initial deviation."""
    problem, plan, ctg = oned_ctg
    k, T = problem.k, problem.T

    def shoot(prefix):
        sep = [row for row in prefix]
        for t in range(T):
            sep.append(ctg.policy(t, np.concatenate(sep[-k:])))
        return np.array(sep)

    X = problem.extended(plan.x)
    delta = np.array([[0.03], [-0.02]])
    dev = shoot(X[:k] + delta) - shoot(X[:k])
    Phi = transition_products(closed_loop_matrices([policy_gain(ctg, t) for t in range(T)]))
    for j in range(T + 1):
        np.testing.assert_allclose(Phi[j] @ delta.ravel(), dev[j:j + k].ravel(), atol=1e-9)


def test_acmpc_h1_step_gain_equals_cost_to_go_policy_gain_off_the_table():
    """The ACMPC QP with H = 1 and no tube is the recursion's own one-step problem wherever
    no constraint is active (before the contact, after the lift-off, before the final step):
    its finite-difference gain must be -E_t^{-1} C_t^T up to the QP tolerance. On the table
    (the QP keeps the constraint, the penalised model does not) they must differ."""
    from acmpc_lib.mpc import ACMPC, MPCConfig
    from acmpc_lib.studies.scenarios import planned_task

    P = planned_task(0.025)
    mpc = ACMPC(P.plan, P.cost_to_go, MPCConfig(H=1, rho=0.0, backend="clarabel"))
    mpc.setup()
    ext = P.problem.extended(P.plan.x)
    on_table = set(P.sliding_steps.tolist())
    for t in (1, 5, 40, 45):
        assert t not in on_table
        fg = feedback_gain(lambda p, t=t: np.asarray(mpc.make_step(t, p).x), ext[t:t + 2],
                           t=t)
        K = policy_gain(P.cost_to_go, t)
        np.testing.assert_allclose(fg.K, K, atol=1e-3 * np.abs(K).max())
    t = int(P.sliding_steps[len(P.sliding_steps) // 3])
    fg = feedback_gain(lambda p: np.asarray(mpc.make_step(t, p).x), ext[t:t + 2], t=t)
    assert np.max(np.abs(fg.K - policy_gain(P.cost_to_go, t))) > 1e-2


# --------------------------------------------------------------------------- tail cost
@pytest.fixture(scope="module")
def sliding_task():
    from acmpc_lib.mpc.cost_to_go import build_cost_to_go
    from acmpc_lib.tasks.sliding import TaskConfig, generate_trajectory

    res = generate_trajectory(TaskConfig(xi=0.025))
    return res.problem, res.plan, build_cost_to_go(res.problem, res.plan)


def test_tail_problem_from_the_plan_separator_is_the_plan_tail(sliding_task):
    from acmpc_lib.studies.stiffness import tail_problem

    problem, plan, ctg = sliding_task
    for t in (0, 8, 30):
        tail = tail_problem(problem, t, ctg.z_plan[t])
        assert tail.T == problem.T - t
        assert tail.cost(plan.x[t:]) == pytest.approx(ctg.value(t, ctg.z_plan[t]), rel=1e-9)
        assert tail.constraint_violation(plan.x[t:]) < 1e-8
    with pytest.raises(ProblemDefinitionError):
        tail_problem(problem, problem.T, ctg.z_plan[0])


@pytest.mark.parametrize("t", [0, 8, 10])
def test_tail_curvature_confirms_the_cost_to_go_curvature(sliding_task, t):
    """Re-solving the true tail problem from perturbed separators gives d^T V_t d along the
    extreme eigenvector, including the negative curvature before contact (t = 6..10), and
    the Gauss-Newton model is wrong at t = 0 (it drops the pull-to-table curvature)."""
    from acmpc_lib.mpc.cost_to_go import build_cost_to_go
    from acmpc_lib.studies.stiffness import tail_curvature

    problem, plan, ctg = sliding_task
    lam, Q = np.linalg.eigh(ctg.V[t])
    tc = tail_curvature(problem, plan, t, Q[:, 0], eps=3e-3)
    assert tc.kkt < 1e-9
    assert tc.curvature == pytest.approx(lam[0], rel=5e-3, abs=1e-7)
    if t > 0:
        assert lam[0] < 0 and tc.curvature < 0   # the table is a non-convex obstacle
    else:
        gn = build_cost_to_go(problem, plan, cost_second_order=False)
        model_gn = float(Q[:, 0] @ gn.V[t] @ Q[:, 0])
        assert abs(model_gn - tc.curvature) > 0.5 * abs(tc.curvature)


def test_tail_curvature_rejects_bad_input(sliding_task):
    from acmpc_lib.studies.stiffness import tail_curvature, tail_problem

    problem, plan, ctg = sliding_task
    with pytest.raises(ProblemDefinitionError, match="direction"):
        tail_curvature(problem, plan, 3, np.zeros(4))
    with pytest.raises(ProblemDefinitionError, match="eps"):
        tail_curvature(problem, plan, 3, np.ones(4), eps=0.0)
    with pytest.raises(ProblemDefinitionError, match="separator"):
        tail_problem(problem, 3, np.array([np.nan, 0.0, 0.0, 0.0]))
