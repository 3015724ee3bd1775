"""Physics checks of the simulator, the contact model and the positions <-> torques map."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.arm.contact import TableContact, effective_mass, rk4_amplification, stable_step_size
from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.arm.simulator import ForceDisturbance, Simulator, simulate
from acmpc_lib.arm.transcription import (
    prefix_from_state,
    state_from_prefix,
    torque_for_next_position,
    torque_from_positions,
    trajectory_torques,
)
from acmpc_lib.errors import ProblemDefinitionError, SolverError
from acmpc_lib.komo.finite_differences import numerical_derivative

ARM = TwoLinkArm()
TAU = 0.01


def _ik_on_table(x: float, y: float, elbow: int = 1) -> np.ndarray:
    """Analytic inverse kinematics of the EE centre (equal link lengths)."""
    l1, l2 = ARM.params.l1, ARM.params.l2
    c2 = (x * x + y * y - l1**2 - l2**2) / (2 * l1 * l2)
    q2 = elbow * np.arccos(c2)
    q1 = np.arctan2(x, -y) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    return np.array([q1, q2])


def _min_jerk(x0: np.ndarray, x1: np.ndarray, T: int) -> np.ndarray:
    s = (np.arange(T) + 1) / T
    return x0 + (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None] * (x1 - x0)


def test_energy_conserved_unforced_frictionless():
    # 2 s of free swing at 1 ms RK4: relative drift of T + V below 1e-6.
    for q0 in ([1.0, 0.5], [np.pi / 2, 0.0], [2.5, -1.0]):
        log = simulate(ARM, q0, [0.5, -1.0], np.zeros((200, 2)))
        E = ARM.energy(log.q, log.dq)
        scale = np.ptp(ARM.kinetic_energy(log.q, log.dq))  # energy exchanged during the swing
        assert scale > 1.0
        assert np.max(np.abs(E - E[0])) / scale < 1e-6


def test_rk4_converges_fourth_order():
    # halving the step cuts the error of a 0.3 s free swing ~16x (independent of a reference)
    q_ref = simulate(ARM, [1.0, 0.5], [0, 0], np.zeros((30, 2)), substeps=80).q[-1]
    e1 = np.abs(simulate(ARM, [1.0, 0.5], [0, 0], np.zeros((30, 2)), substeps=5).q[-1] - q_ref)
    e2 = np.abs(simulate(ARM, [1.0, 0.5], [0, 0], np.zeros((30, 2)), substeps=10).q[-1] - q_ref)
    assert 10 < e1.max() / e2.max() < 22


def test_simulator_matches_forward_dynamics_for_small_step():
    q0, dq0, u = np.array([0.3, -0.4]), np.array([1.0, 2.0]), np.array([20.0, -5.0])
    log = simulate(ARM, q0, dq0, u[None], tau=1e-4, substeps=1)
    ddq = ARM.forward_dynamics(q0, dq0, u)
    assert np.allclose((log.dq[1] - dq0) / 1e-4, ddq, rtol=1e-3)


def test_contact_force_sign_and_direction():
    table = TableContact(height=-0.65)
    assert table.normal_force(0.01, -1.0) == 0.0  # above the table: no force
    assert table.normal_force(-0.001, 0.0) > 0.0  # penetrating at rest: pushes up (+y)
    # moving outwards close to the surface: the raw force goes negative, the clamped one is 0
    f_raw = table.normal_force(-1e-4, 1.0)
    assert f_raw < 0.0
    assert TableContact(clamp=True).normal_force(-1e-4, 1.0) == 0.0
    # generalised force = J^T (0, f): the virtual work along any dq equals f * dp_y
    q = _ik_on_table(0.3, -0.652)
    dq = np.array([0.2, -0.3])
    tau_c, f = table.generalized_force(ARM, q, dq)
    assert f > 0
    assert np.isclose(tau_c @ dq, f * ARM.end_effector_velocity(q, dq)[1])


def test_arm_at_rest_on_table_needs_the_static_torque():
    # With no table force, holding the arm takes G(q); pressing down on the table with
    # f = 200 N takes G(q) - J^T (0, f). Apply the static prediction and check the arm stays.
    table = TableContact(height=-0.65)
    f_n = 200.0
    depth = f_n / table.stiffness
    q0 = _ik_on_table(0.2, -0.65 - depth)
    u = ARM.static_torque(q0, np.array([0.0, f_n]))
    log = simulate(ARM, q0, [0, 0], np.tile(u, (30, 1)), contact=table)
    assert np.abs(log.q - q0).max() < 1e-9
    assert np.allclose(log.contact_force, f_n, rtol=1e-6)
    # and the gravity torque alone is not enough to stay put on the table: it sinks in less
    log_g = simulate(ARM, q0, [0, 0], np.tile(ARM.gravity(q0), (30, 1)), contact=table)
    assert np.abs(log_g.q - q0).max() > 1e-5


def test_drop_on_table_bounces_and_clamped_force_is_nonnegative():
    q0 = _ik_on_table(0.3, -0.55)
    hold = np.tile(ARM.gravity(q0) * 0.0, (40, 1))
    for clamp in (False, True):
        log = simulate(ARM, q0, [0, 0], hold, contact=TableContact(clamp=clamp),
                       record_substeps=True)
        fine = log.substeps
        assert fine is not None and fine.t.shape == (401,)
        assert fine.contact_force.max() > 100.0
        if clamp:
            assert fine.contact_force.min() >= 0.0
        assert np.all(fine.ee[:, 1] > -0.65 - 0.02)  # stiff: never more than 2 cm inside
        assert np.allclose(fine.contact_force[fine.ee[:, 1] > -0.65], 0.0)


def test_stable_step_size_separates_1ms_from_10ms():
    q = _ik_on_table(0.3, -0.65)
    table = TableContact()
    h = stable_step_size(ARM, q, table)
    assert 1e-3 < h < 1e-2
    # a stiffer table needs a smaller step, scaling like 1/sqrt(k) without damping
    soft, stiff = TableContact(damping=0.0), TableContact(stiffness=4 * table.stiffness, damping=0)
    assert np.isclose(stable_step_size(ARM, q, soft) / stable_step_size(ARM, q, stiff), 2.0,
                      rtol=1e-3)
    # undamped RK4 bound: |R(i w h)| = 1 at w h = 2 sqrt(2)
    w = np.sqrt(soft.stiffness / effective_mass(ARM, q))
    assert np.isclose(stable_step_size(ARM, q, soft) * w, 2 * np.sqrt(2), rtol=1e-3)
    assert abs(rk4_amplification(2j * np.sqrt(2))) == pytest.approx(1.0)


def test_too_large_step_with_stiff_table_diverges_with_a_clear_error():
    q0 = _ik_on_table(0.3, -0.60)
    with pytest.raises(SolverError, match="substeps"):
        simulate(ARM, q0, [0, -3.0], np.zeros((100, 2)), contact=TableContact(), substeps=1)


def test_noise_is_seeded_and_reproducible():
    runs = [simulate(ARM, [0.5, 0.5], [0, 0], np.zeros((20, 2)), noise_sigma=25.0, seed=s)
            for s in (7, 7, 8)]
    assert np.array_equal(runs[0].q, runs[1].q)
    assert not np.array_equal(runs[0].q, runs[2].q)
    assert np.allclose(runs[0].applied_torque, runs[0].u + runs[0].noise)
    # reset re-seeds: the same simulator object repeats its noise
    sim = Simulator(ARM, noise_sigma=25.0, seed=3)
    sim.reset([0, 0])
    sim.make_step(np.zeros(2))
    n1 = sim.log.noise.copy()
    sim.reset([0, 0])
    sim.make_step(np.zeros(2))
    assert np.array_equal(n1, sim.log.noise)
    # sample standard deviation roughly 25 N m
    many = simulate(ARM, [0, 0], [0, 0], np.zeros((400, 2)), noise_sigma=25.0, seed=1)
    assert 22 < many.noise.std() < 28


def test_force_disturbance_window_changes_only_after_it_starts():
    dist = ForceDisturbance(force=(3000.0, 4000.0), t_start=0.07, t_end=0.08)
    free = simulate(ARM, [0.5, 0.5], [0, 0], np.zeros((15, 2)))
    hit = simulate(ARM, [0.5, 0.5], [0, 0], np.zeros((15, 2)), disturbance=dist)
    assert np.array_equal(free.q[:8], hit.q[:8])  # up to t = 0.07 s identical
    assert np.abs(hit.q[9] - free.q[9]).max() > 1e-3
    # the impulse F * 0.01 s shows up as EE momentum change ~ J dq in the force direction
    dv = ARM.end_effector_velocity(hit.q[8], hit.dq[8]) - ARM.end_effector_velocity(
        free.q[8], free.dq[8])
    assert dv @ np.array([3.0, 4.0]) > 0


def test_log_shapes_and_times():
    log = simulate(ARM, [1.2, 0.3], [0, 0], np.zeros((5, 2)), contact=TableContact())
    assert log.t.shape == (6,) and np.allclose(log.t, np.arange(6) * TAU)
    assert log.q.shape == log.dq.shape == log.ee.shape == (6, 2)
    assert log.u.shape == log.noise.shape == (5, 2)
    assert np.allclose(log.ee, ARM.forward_kinematics(log.q))
    with pytest.raises(ProblemDefinitionError):
        Simulator(ARM).make_step(np.zeros(2))
    with pytest.raises(ProblemDefinitionError, match="finite"):
        Simulator(ARM).reset([0, 0]).make_step(np.array([np.nan, 0.0]))


# ---------------------------------------------------------------- transcription (3.1.1)
def test_prefix_roundtrip_and_thesis_formula_is_inverse_dynamics():
    q, dq = np.array([0.3, -0.2]), np.array([1.5, -0.5])
    prefix = prefix_from_state(q, dq, TAU)
    q2, dq2 = state_from_prefix(prefix, TAU)
    assert np.allclose(q2, q) and np.allclose(dq2, dq)
    x_next = np.array([0.32, -0.21])
    u = torque_from_positions(ARM, prefix[0], prefix[1], x_next, TAU)
    acc = (x_next - 2 * prefix[1] + prefix[0]) / TAU**2
    assert np.allclose(u, ARM.inverse_dynamics(q, (x_next - q) / TAU, acc))
    assert np.allclose(torque_for_next_position(ARM, q, dq, x_next, TAU), u)


def test_thesis_rule_is_velocity_consistent_for_a_double_integrator():
    # gravity off, a tiny step from rest: the arm is nearly a linear double integrator, and one
    # period of the thesis torque ends with the velocity the prefix rule reads back,
    # (x_next - q) / tau, up to the variation of M within 10 ms.
    arm = TwoLinkArm(type(ARM.params)(g=0.0))
    q, dq = np.array([0.3, 1.0]), np.zeros(2)
    x_next = q + np.array([1e-4, -1e-4])
    u = torque_for_next_position(arm, q, dq, x_next, TAU)
    log = simulate(arm, q, dq, u[None])
    assert np.allclose(log.dq[1], (x_next - q) / TAU, rtol=1e-3)


def test_open_loop_replay_follows_a_smooth_trajectory():
    x0, x1 = np.array([np.pi / 2, 0.0]), np.array([-np.pi / 2, np.pi / 2])
    x = _min_jerk(x0, x1, 50)
    prefix = np.stack([x0, x0])
    errors = {}
    for rule in ("centred", "thesis", "constant_acceleration"):
        u = trajectory_torques(ARM, prefix, x, TAU, rule=rule)
        log = simulate(ARM, *state_from_prefix(prefix, TAU), u)
        errors[rule] = np.abs(log.q[1:] - x).max()
    # the default (centred) rule stays within 0.01 rad over the whole 0.5 s
    assert errors["centred"] < 0.01
    assert errors["centred"] < 0.2 * min(errors["thesis"], errors["constant_acceleration"])


def test_centred_torque_is_exact_for_constant_acceleration_double_integrator():
    arm = TwoLinkArm(type(ARM.params)(g=0.0))
    # around q2 = pi/2 the inertia changes slowly; a constant-acceleration plan
    a = np.array([3.0, -2.0])
    t = (np.arange(-2, 6) + 1) * TAU
    x = np.array([0.2, np.pi / 2]) + 0.5 * t[:, None] ** 2 * a
    u = trajectory_torques(arm, x[:2], x[2:-1], TAU)
    mid, vel = 0.5 * (x[1:-2] + x[2:-1]), np.diff(x, axis=0)[1:-1] / TAU
    rhs = u - arm.bias(mid, vel)
    acc_used = np.linalg.solve(arm.mass_matrix(mid), rhs[..., None])[..., 0]
    assert np.allclose(acc_used[:-1], a)  # the last step assumes rest at the end


def test_thesis_torque_derivative_and_errors():
    x = _min_jerk(np.zeros(2), np.ones(2), 10)
    with pytest.raises(ProblemDefinitionError, match="rule"):
        trajectory_torques(ARM, np.zeros((2, 2)), x, TAU, rule="nope")
    with pytest.raises(ProblemDefinitionError, match="tau"):
        trajectory_torques(ARM, np.zeros((2, 2)), x, -1.0)
    # the thesis torque is affine in x_next with slope M(x_prev) / tau^2 (check by FD)
    q, x2 = np.array([0.3, 0.4]), np.array([0.29, 0.41])
    D = numerical_derivative(lambda xn: torque_from_positions(ARM, x2, q, xn, TAU),
                             q + 0.001, eps=1e-6)
    # plus the derivative of F(q, (x_next - q)/tau) through the velocity
    dF = numerical_derivative(lambda xn: ARM.bias(q, (xn - q) / TAU), q + 0.001, eps=1e-6)
    assert np.allclose(D, ARM.mass_matrix(q) / TAU**2 + dF, rtol=1e-6)


# ---------------------------------------------------------------- CLI
def test_cli_model_and_simulate(capsys):
    import json

    from acmpc_lib.cli import main

    assert main(["model", "--q", "0.3", "0.2", "--dq", "1", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"M", "F", "p", "J"}
    assert np.allclose(out["M"], ARM.mass_matrix(np.array([0.3, 0.2])))
    assert np.allclose(out["p"], ARM.forward_kinematics(np.array([0.3, 0.2])))
    assert main(["simulate", "--q", "1", "0.5", "--dq", "0", "0", "--duration", "0.5",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["energy_drift"] < 1e-6 and len(out["t"]) == len(out["q"]) == 51
    assert main(["simulate", "--q", "1", "0", "--duration", "1", "--table", "-0.9",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["max_contact_force"] > 0
    assert main(["simulate", "--duration", "-1"]) == 2


# ---------------------------------------------------------------- divergence (issue 17.4)
def test_huge_torque_is_a_divergence_error_naming_the_torque_not_a_math_error():
    from acmpc_lib.errors import SimulationDivergedError

    with pytest.raises(SimulationDivergedError) as err:
        simulate(ARM, [1.0, 0.5], [0, 0], np.full((50, 2), 1e5))
    text = str(err.value)
    assert "torque size" in text and "t = " in text and "dq = " in text
    assert isinstance(err.value, SolverError)  # callers catching SolverError still do


def test_divergence_is_caught_at_the_first_substep_beyond_the_speed_bound(monkeypatch):
    """The bound is checked after every RK4 substep: the error's time is the first substep
    at which an unchecked integration of the same run exceeds DQ_MAX."""
    import acmpc_lib.arm.simulator as simulator
    from acmpc_lib.errors import SimulationDivergedError

    u = np.full((3, 2), 3e4)
    with pytest.raises(SimulationDivergedError) as err:
        simulate(ARM, [1.0, 0.5], [0, 0], u)
    t_error = float(str(err.value).split("diverged at t = ")[1].split(" s")[0])
    bound = simulator.DQ_MAX
    monkeypatch.setattr(simulator, "DQ_MAX", np.inf)
    free = simulate(ARM, [1.0, 0.5], [0, 0], u, record_substeps=True).substeps
    beyond = np.abs(free.dq).max(axis=1) > bound
    assert beyond.any()
    first = int(np.argmax(beyond))
    assert np.isclose(free.t[first], t_error, rtol=1e-5)
    assert t_error < TAU * len(u)  # inside the run, not at the end of a control period


def test_contact_divergence_blames_the_step_size_against_the_stable_step():
    from acmpc_lib.errors import SimulationDivergedError

    q0 = _ik_on_table(0.3, -0.60)
    with pytest.raises(SimulationDivergedError, match="stable step") as err:
        simulate(ARM, q0, [0, -3.0], np.zeros((100, 2)), contact=TableContact(), substeps=1)
    assert "torque size" not in str(err.value)


def test_start_deep_inside_the_table_or_too_fast_is_rejected():
    with pytest.raises(ProblemDefinitionError, match="inside the table"):
        Simulator(ARM, TableContact(height=-0.2)).reset([1.0, 0.5])
    with pytest.raises(ProblemDefinitionError, match="rad/s"):
        Simulator(ARM).reset([1.0, 0.5], [1e9, 0.0])


@pytest.mark.parametrize("seed", [-1, 1.5, True, "3"])
def test_bad_seed_is_a_definition_error(seed):
    with pytest.raises(ProblemDefinitionError, match="seed"):
        Simulator(ARM, seed=seed)


def test_numpy_integer_seed_repeats_like_the_python_int():
    a = simulate(ARM, [0.5, 0.5], [0, 0], np.zeros((5, 2)), noise_sigma=25.0, seed=np.int64(3))
    b = simulate(ARM, [0.5, 0.5], [0, 0], np.zeros((5, 2)), noise_sigma=25.0, seed=3)
    assert np.array_equal(a.q, b.q)


@pytest.mark.parametrize("kw", [{"tau": "0.01"}, {"tau": 0.0}, {"tau": np.nan},
                                {"substeps": 2.5}, {"substeps": "10"}, {"substeps": 0},
                                {"noise_sigma": "25"}, {"noise_sigma": -1.0}])
def test_bad_constructor_arguments_are_definition_errors(kw):
    with pytest.raises(ProblemDefinitionError):
        Simulator(ARM, **kw)


def test_a_soft_table_that_lets_the_arm_sink_blames_the_contact():
    """Falling under gravity onto a 1 kN/m table: the EE sinks beyond the 0.1 m bound while
    the RK4 step is stable, so the cause is the contact, not the step or the torque."""
    from acmpc_lib.arm.simulator import PENETRATION_MAX
    from acmpc_lib.errors import SimulationDivergedError

    soft = TableContact(height=-0.3, stiffness=1e3, damping=100.0)
    with pytest.raises(SimulationDivergedError, match="Likely cause: contact") as err:
        simulate(ARM, [1.2, 0.3], [0, 0], np.zeros((100, 2)), contact=soft)
    assert "stiffer table" in str(err.value)
    # the static sink m g / k of the whole arm would be far beyond the bound
    assert ARM.params.m1 * ARM.params.g / soft.stiffness > PENETRATION_MAX


def _period_cases():
    """Random states above, touching and inside the table, with torques from 0 to 400 N m."""
    rng = np.random.default_rng(7)
    cases = []
    for x in np.linspace(0.2, 0.5, 4):
        for depth in (-0.02, 0.0, 0.002):  # above the table, on it, 2 mm inside
            q = _ik_on_table(x, -0.65 - depth)
            cases.append((q, rng.normal(0.0, 2.0, 2), rng.normal(0.0, 150.0, 2)))
    cases.append((np.array([1.4, 0.3]), np.zeros(2), np.zeros(2)))
    return cases


@pytest.mark.parametrize("contact", [None, TableContact(), TableContact(clamp=False)])
def test_one_period_is_reset_then_a_noise_free_step_bit_for_bit(contact):
    """The seam's map: the same numbers as ``reset(q, dq)`` + ``make_step(u)``, while the
    simulator's own run (state, log, random stream) goes on as if nothing happened."""
    ref = Simulator(ARM, contact)
    sim = Simulator(ARM, contact, noise_sigma=5.0, seed=3).reset([1.2, 0.3])
    sim.make_step(np.array([1.0, 2.0]))
    twin = Simulator(ARM, contact, noise_sigma=5.0, seed=3).reset([1.2, 0.3])
    twin.make_step(np.array([1.0, 2.0]))
    for q, dq, u in _period_cases():
        expected = ref.reset(q, dq).make_step(u)
        got = sim.one_period(q, dq, u)
        assert all(np.array_equal(a, b) for a, b in zip(got, expected, strict=True)), (q, dq, u)
    # the run itself is untouched: the next noisy step is the twin's, and so is the log
    assert all(np.array_equal(a, b) for a, b in zip(sim.make_step(np.zeros(2)),
                                                    twin.make_step(np.zeros(2)), strict=True))
    assert np.array_equal(sim.log.q, twin.log.q) and sim.t == twin.t


def test_the_free_motion_fast_path_is_the_substep_loop_bit_for_bit():
    """Without table and disturbance the two-link period runs written out
    (``_free_period_two_link``); recording the substeps takes the general loop of ``_rk4``
    and ``_rhs``. Both give the same numbers to the last bit, and the same error, at the same
    substep, when the arm leaves the physical bounds."""
    from acmpc_lib.errors import SimulationDivergedError

    rng = np.random.default_rng(11)
    fast, loop = Simulator(ARM), Simulator(ARM, record_substeps=True)
    cases = [(rng.uniform(-3, 3, 2), rng.normal(0.0, 5.0, 2), rng.normal(0.0, 300.0, 2))
             for _ in range(200)] + _period_cases()
    for q, dq, u in cases:
        expected = loop.reset(q, dq).make_step(u)
        got = fast.one_period(q, dq, u)
        assert all(np.array_equal(a, b) for a, b in zip(got, expected, strict=True)), (q, dq, u)
    for u in ([3e5, 3e5], [1e9, 0.0]):
        with pytest.raises(SimulationDivergedError) as slow_err:
            loop.reset([1.0, 0.5], [0, 0]).make_step(np.array(u))
        with pytest.raises(SimulationDivergedError) as fast_err:
            fast.one_period([1.0, 0.5], [0, 0], u)
        assert str(fast_err.value) == str(slow_err.value)


def test_one_period_on_any_arm_and_its_errors():
    """The generic path (not the two-link fast path) agrees too; bad inputs are named."""
    from acmpc_lib.arm.pinocchio_arm import course_robot

    pytest.importorskip("pinocchio")
    arm = course_robot("three-link-planar")
    sim = Simulator(arm, TableContact(height=-0.9))
    for q, dq, u in [(np.array([0.3, -0.2, 0.1]), np.array([0.5, 0.0, -1.0]),
                      np.array([10.0, -5.0, 2.0])), (np.zeros(3), np.zeros(3), np.zeros(3))]:
        expected = sim.reset(q, dq).make_step(u)
        assert all(np.array_equal(a, b) for a, b in zip(sim.one_period(q, dq, u), expected,
                                                        strict=True))
    with pytest.raises(ProblemDefinitionError, match="inside the table"):
        Simulator(ARM, TableContact(height=-0.2)).one_period([1.0, 0.5], [0, 0], [0, 0])
    with pytest.raises(ProblemDefinitionError, match="rad/s"):
        Simulator(ARM).one_period([1.0, 0.5], [1e9, 0.0], [0, 0])
    with pytest.raises(ProblemDefinitionError, match="torque"):
        Simulator(ARM).one_period([1.0, 0.5], [0, 0], [np.nan, 0])
    from acmpc_lib.errors import SimulationDivergedError

    with pytest.raises(SimulationDivergedError, match="torque size"):
        Simulator(ARM).one_period([1.0, 0.5], [0, 0], [1e9, 0])


def test_noise_per_joint():
    """One standard deviation per joint: equal entries draw the scalar's noise bit for bit;
    a zero leaves its joint noise-free; over 4000 periods each joint's sample standard
    deviation is its sigma (to 5 %, about 4 standard errors); a wrong count says so."""
    def noise(sigma, steps=4000):
        sim = Simulator(ARM, None, tau=TAU, noise_sigma=sigma, seed=3)
        sim.setup()
        sim.reset(np.zeros(2), np.zeros(2))
        for _ in range(steps):
            sim.make_step(np.zeros(2))
        return sim.log.noise

    assert np.array_equal(noise((7.0, 7.0), 50), noise(7.0, 50))
    per = noise((10.0, 0.0))
    assert np.all(per[:, 1] == 0.0)
    assert abs(np.std(noise((10.0, 2.0))[:, 1]) / 2.0 - 1) < 0.05
    assert abs(np.std(per[:, 0]) / 10.0 - 1) < 0.05
    with pytest.raises(ProblemDefinitionError, match="3 entries; the arm has 2 joints"):
        Simulator(ARM, None, noise_sigma=(1.0, 1.0, 1.0))
    with pytest.raises(ProblemDefinitionError, match="noise_sigma"):
        Simulator(ARM, None, noise_sigma=(1.0, -1.0))
