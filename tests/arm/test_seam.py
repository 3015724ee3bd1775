"""The seam (ZeroOrderHoldSeam) against the simulator itself."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from acmpc_lib.arm.contact import TableContact
from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.arm.seam import SeamFallbackWarning, ZeroOrderHoldSeam
from acmpc_lib.arm.simulator import Simulator, simulate
from acmpc_lib.errors import ProblemDefinitionError

ARM = TwoLinkArm()
TAU = 0.01
TABLE = TableContact(height=-0.65)


def _seam(contact=TABLE, mode="exact", **kw) -> ZeroOrderHoldSeam:
    """The exact mode unless told otherwise (the smooth mode's tests say ``mode="smooth"``)."""
    seam = ZeroOrderHoldSeam(ARM, contact, tau=TAU, mode=mode, **kw)
    seam.reset()
    return seam


def _one_period(q, dq, u, contact=TABLE):
    """An independent simulator instance: hold u for one period, no noise."""
    sim = Simulator(ARM, contact, tau=TAU, substeps=10, noise_sigma=0.0)
    sim.reset(q, dq)
    return sim.make_step(u)


def _contact_state() -> tuple[np.ndarray, np.ndarray]:
    """A pose 2 mm inside the table, the EE moving sideways (sliding)."""
    q2 = 1.2
    # q1 such that the EE centre is at y = -0.652 (solve numerically)
    from scipy.optimize import brentq

    q1 = brentq(lambda a: ARM.forward_kinematics(np.array([a, q2]))[1] + 0.652, -1.6, 0.0)
    return np.array([q1, q2]), np.array([-4.0, 2.0])


@pytest.mark.parametrize("case", ["free", "contact", "fast"])
def test_torque_makes_the_simulator_sample_the_commanded_position(case):
    if case == "contact":
        q, dq = _contact_state()
        assert ARM.forward_kinematics(q)[1] < TABLE.height
    elif case == "fast":
        q, dq = np.array([0.4, 0.9]), np.array([-8.0, 5.0])
    else:
        q, dq = np.array([np.pi / 2, 0.0]), np.zeros(2)
    x_next = q + TAU * dq + np.array([0.03, -0.02])
    seam = _seam()
    u = seam.torque(q, dq, x_next)
    q1, _ = _one_period(q, dq, u)
    np.testing.assert_allclose(q1, x_next, rtol=0, atol=1e-9)
    assert seam.last.converged and seam.fallbacks == 0
    # the thesis rule (inverse dynamics at the start) misses by far more
    from acmpc_lib.arm.transcription import torque_for_next_position

    q_thesis, _ = _one_period(q, dq, torque_for_next_position(ARM, q, dq, x_next, TAU))
    assert np.abs(q_thesis - x_next).max() > 1e3 * np.abs(q1 - x_next).max()


def test_jacobian_against_central_differences_and_the_double_integrator():
    q, dq, u = np.array([0.4, 0.9]), np.array([-2.0, 1.0]), np.array([50.0, -20.0])
    seam = _seam(contact=None)
    J = seam.jacobian(q, dq, u)
    Jc = np.empty((2, 2))
    for j in range(2):
        du = np.zeros(2)
        du[j] = 5.0
        Jc[:, j] = (seam.step(q, dq, u + du)[0] - seam.step(q, dq, u - du)[0]) / 10.0
    np.testing.assert_allclose(J, Jc, rtol=1e-5, atol=1e-12)
    # to leading order in tau, holding u for tau moves the position by tau^2/2 M^-1 u
    approx = 0.5 * TAU**2 * np.linalg.inv(ARM.mass_matrix(q))
    np.testing.assert_allclose(J, approx, rtol=0.1, atol=0.05 * np.abs(approx).max())


def test_prefix_is_built_from_the_last_two_measured_positions():
    seam = _seam()
    q0 = np.array([1.5, 0.1])
    np.testing.assert_array_equal(seam.prefix(0, q0, np.zeros(2)), [q0, q0])  # rest prefix
    q1, dq1 = np.array([1.4, 0.15]), np.array([-20.0, 3.0])
    np.testing.assert_array_equal(seam.prefix(1, q1, dq1), [q0, q1])  # velocity not used
    q2 = np.array([1.3, 0.2])
    np.testing.assert_array_equal(seam.prefix(2, q2, dq1), [q1, q2])
    # a gap in the steps (or a reset) falls back to the backward difference of the state
    np.testing.assert_allclose(seam.prefix(5, q2, dq1), [q2 - TAU * dq1, q2])
    seam.reset()
    np.testing.assert_allclose(seam.prefix(6, q2, dq1), [q2 - TAU * dq1, q2])
    with pytest.raises(ProblemDefinitionError):
        seam.prefix(7, np.array([np.nan, 0.0]), dq1)


def test_trajectory_torques_replay_the_positions_open_loop_in_contact():
    # a short dip into the table and along it
    q0 = np.array([0.3, 1.0])
    steps = np.linspace(0.0, 1.0, 12)[1:, None]
    x = q0 + steps * np.array([-0.5, 0.4])
    seam = _seam()
    u, qs, dqs = seam.trajectory(q0, np.zeros(2), x)
    log = simulate(ARM, q0, np.zeros(2), u, contact=TABLE, tau=TAU)
    np.testing.assert_allclose(log.q[1:], x, rtol=0, atol=1e-4)
    np.testing.assert_allclose(log.q, qs, atol=1e-12)
    np.testing.assert_allclose(log.dq, dqs, atol=1e-9)
    assert seam.fallbacks == 0


def test_exact_positions_leave_an_alternating_torque_mode():
    # gravity off, far from the table: nearly a double integrator, whose sampled positions
    # fix only the mean of consecutive torques, x_t - 2 x_{t-1} + x_{t-2} = tau^2 (u_t +
    # u_{t-1}) / (2 M). A constant acceleration a from rest therefore takes u = 2 M a, ~0,
    # 2 M a, ... instead of M a every period.
    arm = TwoLinkArm(type(ARM.params)(g=0.0))
    seam = ZeroOrderHoldSeam(arm, None, tau=TAU, mode="exact").setup()
    q0, a = np.array([0.3, 1.0]), np.array([1.0, -1.0])
    k = np.arange(1, 7)[:, None]
    x = q0 + 0.5 * a * (k * TAU) ** 2  # constant acceleration from rest, at the instants
    u, _, _ = seam.trajectory(q0, np.zeros(2), x)
    ma = arm.mass_matrix(q0) @ a
    np.testing.assert_allclose(u, np.repeat(ma[None], 6, 0), rtol=2e-2, atol=2e-2)
    # the KOMO plan from the rest prefix x_{-2} = x_{-1} asks x_0 - q0 = a tau^2 instead
    x2 = q0 + a * TAU**2 * (k * (k + 1) / 2)  # second differences a tau^2 from the start
    u2, _, _ = seam.trajectory(q0, np.zeros(2), x2)
    assert np.allclose(u2[0], 2 * ma, rtol=2e-2)
    assert np.allclose(u2[1], 0 * ma, atol=0.05 * np.abs(ma).max())
    assert np.allclose(u2[2], 2 * ma, rtol=3e-2)


def test_smooth_fallback_is_counted_and_warned_and_more_iterations_settle_it():
    """The smooth mode's iteration limit is its own (``smooth_max_iter``): one Gauss-Newton
    iteration from a far guess does not settle (warned, counted, the hint names the knob);
    the default settles the same problem, at a minimiser of the objective."""
    q, dq = np.array([0.4, 0.9]), np.array([-8.0, 5.0])
    x_next, v_next = q + np.array([0.3, -0.4]), dq + np.array([40.0, -60.0])
    seam = _seam(mode="smooth", smooth_max_iter=1)
    seam.prefix(4, q, dq)
    seam.prefix(5, q, dq)
    with pytest.warns(SeamFallbackWarning, match="smooth_max_iter"):
        u_one = seam.torque(q, dq, x_next, v_next=v_next, u0=np.zeros(2))
    assert seam.fallbacks == 1 and not seam.last.converged
    full = _seam(mode="smooth")
    full.prefix(4, q, dq)
    full.prefix(5, q, dq)
    with warnings.catch_warnings():
        warnings.simplefilter("error", SeamFallbackWarning)
        u = full.torque(q, dq, x_next, v_next=v_next, u0=np.zeros(2))
    assert full.last.converged and full.fallbacks == 0
    beta = full.weight
    assert _objective(q, dq, u, x_next, v_next, beta) < _objective(q, dq, u_one, x_next, v_next,
                                                                   beta)
    with pytest.raises(ProblemDefinitionError, match="smooth_max_iter"):
        ZeroOrderHoldSeam(ARM, smooth_max_iter=0)


def test_fallback_is_counted_and_warned():
    seam = _seam(max_iter=1, tol=1e-15, jump_tol=1e-15)
    q, dq = np.array([0.4, 0.9]), np.array([-8.0, 5.0])
    with pytest.warns(SeamFallbackWarning, match="Newton stopped"):
        seam.torque(q, dq, q + np.array([0.2, -0.3]))
    assert seam.fallbacks == 1
    seam.reset()
    assert seam.fallbacks == 0 and seam.discontinuities == 0
    with pytest.raises(ProblemDefinitionError):
        ZeroOrderHoldSeam(ARM, tol=0.0, mode="exact")
    with pytest.raises(ProblemDefinitionError):
        seam.torque(q, dq, np.array([np.inf, 0.0]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _seam().torque(q, dq, q + TAU * dq)  # the default converges silently


def test_the_one_step_map_jumps_at_an_impact_and_the_seam_counts_it():
    # falling onto the table at 1 m/s from 4 mm above: along a line of torques the next height
    # jumps where an RK4 stage crosses the surface (the damper force switches on)
    seam = _seam()
    q = _pose_above_table(0.004)
    dq = np.linalg.solve(ARM.jacobian(q), np.array([0.0, -1.0]))
    line = ARM.gravity(q)[None] + np.linspace(-2000, 2000, 801)[:, None] * np.array([1.0, 0.4])
    y = np.array([ARM.forward_kinematics(seam.step(q, dq, u)[0])[1] for u in line])
    dy = np.abs(np.diff(y))
    assert (dy > 20 * np.median(dy)).sum() >= 1
    # aiming into such a gap: the seam stops at the jump, below jump_tol, silently counted
    hits = 0
    for target_y in np.linspace(y.min(), y.max(), 25)[1:-1]:
        x_next = seam.step(q, dq, line[np.argmin(np.abs(y - target_y))])[0]
        x_next = x_next + np.array([0.0, 1e-5])
        u = seam.torque(q, dq, x_next)
        assert np.abs(seam.step(q, dq, u)[0] - x_next).max() <= seam.jump_tol
        hits += 1
    assert hits and seam.fallbacks == 0
    assert seam.discontinuities >= 1


def _pose_above_table(height: float) -> np.ndarray:
    from scipy.optimize import brentq

    q2 = 1.0
    q1 = brentq(lambda a: ARM.forward_kinematics(np.array([a, q2]))[1] - (TABLE.height + height),
                -1.6, 0.0)
    return np.array([q1, q2])


def test_a_state_deep_below_the_nominal_table_is_mapped_as_free_motion():
    """When the real table is lower than the controller's, the arm can be measured deeper
    inside the nominal table than any contact allows: the map then is the free simulator's."""
    from scipy.optimize import brentq

    q2 = 0.5
    q1 = brentq(lambda a: ARM.forward_kinematics(np.array([a, q2]))[1] + 0.65 + 0.12,
                -1.6, 0.0)
    q, dq, u = np.array([q1, q2]), np.array([0.3, -0.2]), np.array([50.0, -20.0])
    seam = _seam()
    q_next, dq_next = seam.step(q, dq, u)
    free_q, free_dq = _one_period(q, dq, u, contact=None)
    np.testing.assert_array_equal(q_next, free_q)
    np.testing.assert_array_equal(dq_next, free_dq)
    assert seam.outside_model == 1
    seam.step(*_contact_state(), u)          # 2 mm inside: the nominal table acts
    assert seam.outside_model == 1
    seam.reset()
    assert seam.outside_model == 0


# ------------------------------------------------------------------ the smooth mode (issue 21)
def _objective(q, dq, u, x_next, v_next, beta):
    """The smooth mode's least squares, evaluated on an independent free-motion simulator."""
    q1, dq1 = _one_period(q, dq, u, contact=None)
    r = np.concatenate([q1 - x_next, beta * TAU * (dq1 - v_next)])
    return float(r @ r)


@pytest.mark.parametrize("beta", [0.3, 0.8, 2.0])
def test_smooth_torque_minimises_position_and_velocity_error_on_the_simulator(beta):
    q, dq = np.array([0.4, 0.9]), np.array([-8.0, 5.0])
    x_next = q + TAU * dq + np.array([0.03, -0.02])
    v_next = dq + np.array([4.0, -6.0])
    seam = _seam(mode="smooth", weight=beta)
    seam.prefix(3, q, dq)  # a measurement without history: the first period's weight ...
    seam.prefix(4, q, dq)  # ... and with history: the weight itself
    u = seam.torque(q, dq, x_next, v_next=v_next)
    assert seam.last.converged and not seam.fallbacks
    # the gradient of the objective, by central differences on the simulator, vanishes
    f0 = _objective(q, dq, u, x_next, v_next, beta)
    h = 1.0  # N m
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        fp = _objective(q, dq, u + e, x_next, v_next, beta)
        fm = _objective(q, dq, u - e, x_next, v_next, beta)
        assert abs(fp - fm) / (2 * h) <= 1e-6 * (fp + fm - 2 * f0) / h**2 * 1e3
        assert fp >= f0 and fm >= f0  # a minimum, not a saddle
    # the weight trades the two: more velocity weight, closer velocity, farther position
    q1, dq1 = _one_period(q, dq, u, contact=None)
    soft = _seam(mode="smooth", weight=beta / 2)
    soft.prefix(4, q, dq)
    soft._starting = False
    q1s, dq1s = _one_period(q, dq, soft.torque(q, dq, x_next, v_next=v_next), contact=None)
    assert np.linalg.norm(dq1 - v_next) < np.linalg.norm(dq1s - v_next)
    assert np.linalg.norm(q1 - x_next) > np.linalg.norm(q1s - x_next)


def test_smooth_weight_zero_is_the_exact_position_match_in_free_motion():
    q, dq = np.array([0.4, 0.9]), np.array([-8.0, 5.0])
    x_next = q + TAU * dq + np.array([0.03, -0.02])
    smooth = _seam(contact=None, mode="smooth", weight=0.0, start_weight=0.0)
    exact = _seam(contact=None, mode="exact")
    u_s = smooth.torque(q, dq, x_next, v_next=np.zeros(2))
    np.testing.assert_allclose(u_s, exact.torque(q, dq, x_next), rtol=1e-7)
    np.testing.assert_allclose(_one_period(q, dq, u_s, contact=None)[0], x_next, atol=1e-9)


def test_smooth_map_is_free_motion_below_the_nominal_table():
    # the arm deeper in the nominal table than any contact: a table lower than the model's
    q, dq = _contact_state()
    q_low = q + np.array([0.0, 0.05])
    smooth = _seam(mode="smooth")
    assert ARM.forward_kinematics(q)[1] < TABLE.height
    u = np.array([100.0, -50.0])
    for state in (q, q_low):
        got = smooth.step(state, dq, u)
        want = _one_period(state, dq, u, contact=None)
        np.testing.assert_allclose(got[0], want[0], rtol=0, atol=1e-14)
        np.testing.assert_allclose(got[1], want[1], rtol=0, atol=1e-12)
        # ... while the exact mode's map has the table there (it pushes the arm out)
        assert not np.allclose(_seam(mode="exact").step(q, dq, u)[1], want[1])


def test_double_integrator_error_eigenvalues_of_the_smooth_weight():
    # the module docstring's claim: the hold's error map has eigenvalues 0 and
    # (b - 1/4)/(b + 1/4), b = beta^2, whatever tau (here 1: unit time); checked against the
    # least squares solved numerically
    tau = 1.0
    for beta in (0.0, 0.3, 0.5, 0.8):
        cols = []
        for e0 in (np.array([1e-3, 0.0]), np.array([0.0, 1e-3])):
            p, v = e0[0], e0[1] / tau  # error in position and (tau x) velocity
            A = np.array([[tau**2 / 2], [beta * tau * tau]])
            b = -np.array([p + tau * v, beta * tau * v])
            a = np.linalg.lstsq(A, b, rcond=None)[0][0]
            cols.append([p + tau * v + tau**2 / 2 * a, tau * (v + tau * a)])
        lam = np.sort(np.linalg.eigvals(np.array(cols).T / 1e-3).real)
        bb = beta**2
        np.testing.assert_allclose(lam, np.sort([0.0, (bb - 0.25) / (bb + 0.25)]), atol=1e-12)


def test_seam_rejects_a_bad_mode_and_weight():
    with pytest.raises(ProblemDefinitionError, match="seam mode"):
        ZeroOrderHoldSeam(ARM, mode="smoth")
    for bad in (-0.1, float("nan"), 1e3, "0.5"):
        with pytest.raises(ProblemDefinitionError, match="weight"):
            ZeroOrderHoldSeam(ARM, weight=bad)


@pytest.mark.parametrize("robot", ["three-link-planar", "ur5"])
def test_the_tangent_linear_jacobian_reaches_the_same_minimiser_in_fewer_simulations(robot):
    """On an arm of 3 or more joints with derivatives the smooth mode differentiates its
    free-motion map by the simulator's tangent-linear pass ("auto"). Against forward
    differences ("fd"): fewer one-period simulations, and a minimiser at least as exact (the
    objective's gradient, by central differences on an independent simulator, is no larger:
    the forward-difference Jacobian's error moves its fixed point along the objective's
    flat directions, here by ~1e-4 of the torque)."""
    pytest.importorskip("pinocchio", reason="pin is pinned in environment.txt")
    from acmpc_lib.arm.pinocchio_arm import course_robot

    arm = course_robot(robot)
    rng = np.random.default_rng(5)
    q, dq = rng.uniform(-1.0, 1.0, arm.n), rng.uniform(-3.0, 3.0, arm.n)
    x_next, v_next = q + TAU * dq + rng.uniform(-0.02, 0.02, arm.n), dq + rng.uniform(-5, 5, arm.n)
    sim = Simulator(arm, None, tau=TAU, noise_sigma=0.0).setup()
    w = ZeroOrderHoldSeam(arm).weight * TAU

    def f(u):
        q1, dq1 = sim.one_period(q, dq, u)
        r = np.concatenate([q1 - x_next, w * (dq1 - v_next)])
        return float(r @ r)

    answers = {}
    for how in ("auto", "fd"):
        seam = ZeroOrderHoldSeam(arm, None, tau=TAU, smooth_jacobian=how).setup()
        seam.prefix(4, q, dq)
        seam.prefix(5, q, dq)
        u = seam.torque(q, dq, x_next, v_next=v_next)
        grad = np.array([f(u + e) - f(u - e) for e in np.eye(arm.n) * 1e-2]) / 2e-2
        answers[how] = (u, seam.last, float(np.abs(grad).max()))
    (u_a, sol_a, g_a), (u_f, sol_f, g_f) = answers["auto"], answers["fd"]
    assert sol_a.converged and sol_f.converged
    assert sol_a.map_evaluations < sol_f.map_evaluations
    assert g_a <= max(g_f, 1e-12)
    assert np.max(np.abs(u_a - u_f)) <= 1e-3 * np.abs(u_f).max()
    with pytest.raises(ProblemDefinitionError, match="smooth_jacobian"):
        ZeroOrderHoldSeam(arm, smooth_jacobian="exact")
