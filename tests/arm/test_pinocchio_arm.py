"""The pinocchio arm: the thesis's arm as a URDF against the exact model, and protocol-level
checks (finite differences, the Lagrangian, energy) on a three-link planar arm."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio", reason="pin is pinned in environment.txt")

from acmpc_lib.arm import pinocchio_arm  # noqa: E402
from acmpc_lib.arm.contact import TableContact  # noqa: E402
from acmpc_lib.arm.model import ArmModel, JointLimits  # noqa: E402
from acmpc_lib.arm.pinocchio_arm import (  # noqa: E402
    ROBOTS_DIR,
    PinocchioArm,
    course_robot,
)
from acmpc_lib.arm.robot import TwoLinkArm  # noqa: E402
from acmpc_lib.arm.simulator import ForceDisturbance, Simulator, simulate  # noqa: E402
from acmpc_lib.errors import ProblemDefinitionError  # noqa: E402
from acmpc_lib.komo.finite_differences import numerical_derivative  # noqa: E402

EXACT = TwoLinkArm()
TWO = course_robot("two-link")
THREE = course_robot("three-link-planar")
THREE_3D = PinocchioArm.from_urdf(ROBOTS_DIR / "three_link_planar.urdf", "ee")


def _states(arm: ArmModel, count: int, seed: int) -> tuple[np.ndarray, ...]:
    """``count`` random states: angles in +-pi, speeds ~3 rad/s, torques ~50 N m, forces
    ~500 N on the contact point."""
    rng = np.random.default_rng(seed)
    return (rng.uniform(-np.pi, np.pi, (count, arm.n)), rng.normal(0.0, 3.0, (count, arm.n)),
            rng.normal(0.0, 50.0, (count, arm.n)), rng.normal(0.0, 500.0, (count, arm.dim)))


# ---------------------------------------------------------------------- the URDF cross-check
def test_two_link_urdf_equals_the_exact_model_at_100_states():
    """M, F, the end-effector and its Jacobian of data/robots/two_link.urdf through pinocchio
    equal TwoLinkArm's (thesis 5.2.1, Lagrange by hand) to 1e-10. The 2-D point is the world
    (x, z) of the frame "ee" (plane_axes=(0, 2)); gravity along -z is the course's -y."""
    q, dq, u, f = _states(EXACT, 100, seed=27)
    pairs = {
        "M": (TWO.mass_matrix(q), EXACT.mass_matrix(q)),
        "F": (TWO.bias(q, dq), EXACT.bias(q, dq)),
        "p": (TWO.forward_kinematics(q), EXACT.forward_kinematics(q)),
        "J": (TWO.jacobian(q), EXACT.jacobian(q)),
        "H": (TWO.kinematic_hessian(q), EXACT.kinematic_hessian(q)),
        "G": (TWO.gravity(q), EXACT.gravity(q)),
        "V": (TWO.potential_energy(q), EXACT.potential_energy(q)),
        "T": (TWO.kinetic_energy(q, dq), EXACT.kinetic_energy(q, dq)),
    }
    for name, (a, b) in pairs.items():
        assert a.shape == b.shape, name
        assert np.max(np.abs(a - b)) < 1e-10, (name, np.max(np.abs(a - b)))
    # forward dynamics: pinocchio's ABA against the exact model's 2x2 solve of M^-1 (u - F),
    # with and without a force on the end-effector
    for force in (None, f):
        ddq = TWO.forward_dynamics(q, dq, u, force)
        assert np.max(np.abs(ddq - EXACT.forward_dynamics(q, dq, u, force))) < 1e-10


def test_two_link_urdf_limits_are_the_stated_placeholders():
    lim = TWO.joint_limits
    assert lim.n == 2 and np.allclose(lim.upper, 2 * np.pi) and np.allclose(lim.lower, -2 * np.pi)
    assert EXACT.joint_limits.torque is None and np.all(np.isinf(EXACT.joint_limits.upper))


def test_the_simulator_runs_a_pinocchio_arm_like_the_exact_one():
    """The simulator's numpy path (any model) against its unrolled two-link path: the same
    arm, noise, table contact and disturbance give the same run."""
    push = ForceDisturbance(force=(500.0, -2000.0), t_start=0.01, t_end=0.03)  # down, on
    kw = dict(contact=TableContact(height=-0.65), noise_sigma=25.0, seed=3, disturbance=push,
              record_substeps=True)
    u = np.tile([60.0, -20.0], (8, 1))
    a = simulate(EXACT, [0.7, 0.5], [-3.0, 0.0], u, **kw)
    b = simulate(TWO, [0.7, 0.5], [-3.0, 0.0], u, **kw)
    # the run hits the table, and the raw force goes negative as the arm leaves it
    assert np.max(a.substeps.contact_force) > 1e3 and np.min(a.substeps.contact_force_raw) < 0
    for name in ("q", "dq", "ee", "contact_force", "contact_force_raw"):
        x, y = getattr(a.substeps, name), getattr(b.substeps, name)
        assert np.max(np.abs(x - y)) <= 1e-9 * max(1.0, np.max(np.abs(x))), name
    assert np.array_equal(a.noise, b.noise)


# ---------------------------------------------------------------------- protocol-level checks
ARMS = {"exact two-link": EXACT, "two-link URDF": TWO, "three-link planar": THREE,
        "three-link in 3-D": THREE_3D}


@pytest.mark.parametrize("name", ARMS)
def test_protocol_shapes_and_batches(name):
    arm = ARMS[name]
    assert isinstance(arm, ArmModel) and isinstance(arm.joint_limits, JointLimits)
    n, dim = arm.n, arm.dim
    q = np.random.default_rng(1).normal(size=(3, 4, n))
    assert arm.mass_matrix(q).shape == (3, 4, n, n)
    assert arm.bias(q, q).shape == (3, 4, n)
    assert arm.forward_kinematics(q).shape == (3, 4, dim)
    assert arm.jacobian(q).shape == (3, 4, dim, n)
    assert arm.kinematic_hessian(q).shape == (3, 4, dim, n, n)
    assert arm.table_distance(q, -0.5).shape == (3, 4)
    assert arm.energy(q, q).shape == (3, 4)
    # a batch is the states one by one
    one = np.stack([arm.mass_matrix(x) for x in q.reshape(-1, n)]).reshape(3, 4, n, n)
    assert np.array_equal(arm.mass_matrix(q), one)


@pytest.mark.parametrize("name", ARMS)
def test_jacobian_and_hessian_against_central_differences(name):
    arm = ARMS[name]
    for q in _states(arm, 5, seed=5)[0]:
        J_fd = numerical_derivative(arm.forward_kinematics, q)
        assert np.allclose(arm.jacobian(q), J_fd, rtol=0, atol=1e-8)
        H_fd = numerical_derivative(lambda x, a=arm: a.jacobian(x).ravel(), q)
        H = arm.kinematic_hessian(q)
        assert np.allclose(H.reshape(arm.dim * arm.n, arm.n), H_fd, rtol=0, atol=1e-7)
        assert np.allclose(H, np.swapaxes(H, -1, -2), rtol=0, atol=1e-14)
        g_fd = numerical_derivative(lambda x, a=arm: a.table_distance(x, 0.3), q)[0]
        assert np.allclose(arm.table_distance_jacobian(q), g_fd, rtol=0, atol=1e-8)


@pytest.mark.parametrize("name", ARMS)
def test_mass_matrix_is_symmetric_positive_definite(name):
    arm = ARMS[name]
    M = arm.mass_matrix(_states(arm, 50, seed=6)[0])
    assert np.array_equal(M, np.swapaxes(M, -1, -2))
    assert np.min(np.linalg.eigvalsh(M)) > 0.0


@pytest.mark.parametrize("name", ARMS)
def test_bias_is_the_lagrangian_and_zero_acceleration_inverse_dynamics(name):
    """``F = dM/dt dq - dT/dq + dV/dq`` from finite differences of M, T and V (the
    Euler-Lagrange equations), and ``F = rnea(q, dq, 0)``, ``G = F(q, 0)``."""
    arm = ARMS[name]
    q_all, dq_all, u_all, f_all = _states(arm, 4, seed=7)
    for q, dq, u, f in zip(q_all, dq_all, u_all, f_all, strict=True):
        dM = numerical_derivative(lambda x, a=arm: a.mass_matrix(x).ravel(), q)
        M_dot = (dM @ dq).reshape(arm.n, arm.n)
        dT = numerical_derivative(lambda x, a=arm, v=dq: a.kinetic_energy(x, v), q)[0]
        dV = numerical_derivative(arm.potential_energy, q)[0]
        F = arm.bias(q, dq)
        assert np.allclose(F, M_dot @ dq - dT + dV, rtol=1e-7, atol=1e-6)
        assert np.allclose(arm.gravity(q), dV, rtol=1e-7, atol=1e-6)
        assert np.allclose(F, arm.inverse_dynamics(q, dq, np.zeros(arm.n)), rtol=0, atol=1e-10)
        assert np.allclose(arm.gravity(q), arm.bias(q, np.zeros(arm.n)), rtol=0, atol=1e-10)
        # forward dynamics (ABA for pinocchio) = M^-1 (u + J^T f - F) (CRBA + RNEA)
        rhs = u + arm.jacobian(q).T @ f - F
        ddq = arm.forward_dynamics(q, dq, u, f)
        assert np.allclose(arm.mass_matrix(q) @ ddq, rhs, rtol=1e-10, atol=1e-9)
        assert np.isclose(arm.kinetic_energy(q, dq), 0.5 * dq @ arm.mass_matrix(q) @ dq,
                          rtol=1e-12)


@pytest.mark.parametrize("name", ["three-link planar", "three-link in 3-D"])
def test_free_three_link_arm_conserves_energy_in_the_simulator(name):
    """0.3 s of free swing, no torque, no table, 1 ms RK4 substeps: T + V drifts by less than
    1e-6 of the kinetic energy exchanged during the swing."""
    arm = ARMS[name]
    log = simulate(arm, [1.0, -0.6, 0.8], [0.5, -1.0, 2.0], np.zeros((30, 3)))
    assert log.q.shape == (31, 3) and log.ee.shape == (31, arm.dim)
    E = arm.energy(log.q, log.dq)
    scale = np.ptp(arm.kinetic_energy(log.q, log.dq))
    assert scale > 1.0
    assert np.max(np.abs(E - E[0])) / scale < 1e-6
    # and the arm moved under gravity (the test is not vacuous)
    assert np.max(np.abs(log.q[-1] - log.q[0])) > 0.1


def test_the_table_only_dissipates_when_the_three_link_arm_falls_on_it():
    """With the raw spring-damper force ``f = -k D - d dD/dt`` the arm's energy plus the
    spring's ``k D^2 / 2`` can only fall (at the rate ``d (dD/dt)^2``): checked at every RK4
    substep of a fall onto the table, and the damper does take energy out."""
    table = TableContact(height=-0.9)
    log = simulate(THREE, [0.3, 0.2, 0.1], [0, 0, 0], np.zeros((60, 3)), contact=table,
                   record_substeps=True).substeps
    assert np.count_nonzero(log.contact_force) > 100  # it lands and stays in contact
    D = np.minimum(log.ee[:, -1] - table.height, 0.0)
    E = THREE.energy(log.q, log.dq) + 0.5 * table.stiffness * D**2
    scale = np.ptp(THREE.kinetic_energy(log.q, log.dq))
    assert np.max(np.diff(E)) < 1e-6 * scale  # RK4 round-off only
    assert E[0] - E[-1] > 1e-3 * scale


def test_the_3d_model_is_the_planar_one_with_the_y_row():
    q = _states(THREE, 10, seed=8)[0]
    p3, p2 = THREE_3D.forward_kinematics(q), THREE.forward_kinematics(q)
    assert np.array_equal(p3[:, [0, 2]], p2) and np.allclose(p3[:, 1], 0.0)
    assert np.allclose(THREE_3D.mass_matrix(q), THREE.mass_matrix(q), rtol=0, atol=1e-14)


# ---------------------------------------------------------------------- workspace, bad input
def test_each_arm_owns_its_workspace_and_the_module_holds_none():
    other = course_robot("three-link-planar")
    assert other.data is not THREE.data and other.model is not THREE.model
    kinds = (pin.Model, pin.Data)
    assert not [k for k, v in vars(pinocchio_arm).items() if isinstance(v, kinds)]


def test_the_library_imports_without_pinocchio():
    code = ("import sys; import acmpc_lib.arm, acmpc_lib.arm.pinocchio_arm; "
            "assert 'pinocchio' not in sys.modules, 'pinocchio imported eagerly'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


URDF = """<?xml version="1.0"?>
<robot name="bad">
  <link name="base"/>
  <joint name="j1" type="{kind}">
    <parent link="base"/><child link="l1"/><axis xyz="0 -1 0"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
  <link name="l1"><inertial><origin xyz="0 0 -0.2"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j2" type="revolute">
    <parent link="{parent}"/><child link="l2"/><origin xyz="0 0 -0.4"/><axis xyz="0 -1 0"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
  <link name="l2"><inertial><origin xyz="0 0 -0.2"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="tip" type="fixed"><parent link="l1"/><child link="ee"/>
    <origin xyz="0 0 -0.4"/></joint>
  <link name="ee"/>
</robot>
"""


@pytest.mark.parametrize("kind, parent, contact, match", [
    ("continuous", "l1", "ee", "configuration coordinates"),
    ("prismatic", "l1", "ee", "only one-axis revolute"),
    ("revolute", "l1", "ee", "do not move the contact frame"),  # 'ee' hangs from l1, not l2
    ("revolute", "l1", "nowhere", "no frame"),
])
def test_a_urdf_the_protocol_cannot_take_is_refused_by_name(tmp_path, kind, parent, contact,
                                                            match):
    path = tmp_path / "bad.urdf"
    path.write_text(URDF.format(kind=kind, parent=parent))
    with pytest.raises(ProblemDefinitionError, match=match):
        PinocchioArm.from_urdf(path, contact_frame=contact)


@pytest.mark.parametrize("axes", [(0, 1), (1, 2)])
def test_a_plane_the_arm_does_not_move_in_is_refused(axes):
    with pytest.raises(ProblemDefinitionError, match="not planar"):
        PinocchioArm.from_urdf(ROBOTS_DIR / "two_link.urdf", "ee", plane_axes=axes)


@pytest.mark.parametrize("axes", [(0, 0), (0, 3), "xz", (0, 1, 2), (0.5, 2)])
def test_bad_plane_axes_and_paths_are_definition_errors(axes):
    with pytest.raises(ProblemDefinitionError, match="plane_axes"):
        PinocchioArm.from_urdf(ROBOTS_DIR / "two_link.urdf", "ee", plane_axes=axes)


def test_bad_file_robot_shape_and_disturbance_are_definition_errors(tmp_path):
    with pytest.raises(ProblemDefinitionError, match="no URDF file"):
        PinocchioArm.from_urdf(tmp_path / "missing.urdf", "ee")
    with pytest.raises(ProblemDefinitionError, match="unknown robot"):
        course_robot("panda")
    with pytest.raises(ProblemDefinitionError, match="length 3"):
        THREE.mass_matrix(np.zeros(2))
    with pytest.raises(ProblemDefinitionError, match="disturbance force"):
        Simulator(THREE_3D, disturbance=ForceDisturbance())
    with pytest.raises(ProblemDefinitionError, match=r"shape \(3,\)"):
        Simulator(THREE).reset(np.zeros(2))
    with pytest.raises(ProblemDefinitionError, match=r"expected \(K, 3\)"):
        simulate(THREE, np.zeros(3), np.zeros(3), np.zeros((4, 2)))


def test_the_seam_reads_n_from_the_model():
    """The zero-order-hold seam on the three-link arm: the exact mode's torque held for one
    period (on an independent simulator) lands on the commanded position, and the prefix is
    (2, 3)."""
    from acmpc_lib.arm.seam import ZeroOrderHoldSeam

    seam = ZeroOrderHoldSeam(THREE, None, tau=0.01, mode="exact")
    seam.reset()
    q, dq = np.array([0.4, 0.9, -0.3]), np.array([-3.0, 2.0, 1.0])
    assert seam.prefix(0, q, dq).shape == (2, 3)
    x_next = q + 0.01 * dq + np.array([0.01, -0.02, 0.005])
    u = seam.torque(q, dq, x_next)
    sim = Simulator(THREE, None, tau=0.01, substeps=10)
    sim.reset(q, dq)
    assert np.max(np.abs(sim.make_step(u)[0] - x_next)) < 1e-9


def test_a_pickled_arm_is_the_same_model_with_its_own_workspace():
    """Parallel scenario workers receive the arm pickled (issue 27): the copy computes the
    same dynamics and does not share the original's pinocchio workspace."""
    import pickle

    copy = pickle.loads(pickle.dumps(THREE))
    q, dq, u, _ = _states(THREE, 3, seed=7)
    assert copy.n == THREE.n and copy.dim == THREE.dim and copy.name == THREE.name
    assert copy.data is not THREE.data
    np.testing.assert_array_equal(copy.mass_matrix(q), THREE.mass_matrix(q))
    np.testing.assert_array_equal(copy.forward_dynamics(q, dq, u),
                                  THREE.forward_dynamics(q, dq, u))
    np.testing.assert_array_equal(copy.joint_limits.upper, THREE.joint_limits.upper)


# ------------------------------------------------------------------ derivatives of the dynamics
def _central(fn, args, k, h):
    """Central differences of ``fn(*args)`` in ``args[k]``, one column per coordinate."""
    n = len(args[k])
    cols = []
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        plus, minus = list(args), list(args)
        plus[k], minus[k] = args[k] + e, args[k] - e
        cols.append((np.asarray(fn(*plus)) - np.asarray(fn(*minus))) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("name", ["three-link-planar", "ur5"])
def test_forward_dynamics_derivatives_against_central_differences(name):
    arm = course_robot(name)
    rng = np.random.default_rng(3)
    for _ in range(5):
        args = [rng.uniform(-2, 2, arm.n), rng.uniform(-3, 3, arm.n), rng.uniform(-20, 20, arm.n)]
        ddq, *derivs = arm.forward_dynamics_derivatives(*args)
        np.testing.assert_allclose(ddq, arm.forward_dynamics(*args), rtol=1e-12, atol=1e-12)
        for k, got in enumerate(derivs):  # d/dq, d/d dq, d/du
            fd = _central(arm.forward_dynamics, args, k, 1e-6)
            np.testing.assert_allclose(got, fd, rtol=0, atol=1e-6 * max(1.0, np.abs(fd).max()))
    with pytest.raises(ProblemDefinitionError, match="one state"):
        arm.forward_dynamics_derivatives(np.zeros((2, arm.n)), np.zeros((2, arm.n)),
                                         np.zeros((2, arm.n)))


@pytest.mark.parametrize("name", ["three-link-planar", "ur5"])
def test_one_period_sensitivity_is_the_derivative_of_one_period(name):
    """The tangent-linear RK4 pass against central differences of the map itself (what
    the seam's Gauss-Newton differentiates), at a moving state with a large torque."""
    arm = course_robot(name)
    sim = Simulator(arm, None, tau=0.01, noise_sigma=0.0).setup()
    rng = np.random.default_rng(4)
    q, dq, u = rng.uniform(-1.5, 1.5, arm.n), rng.uniform(-4, 4, arm.n), rng.uniform(-50, 50, arm.n)
    d_q, d_dq = sim.one_period_sensitivity(q, dq, u)
    for k, got in ((0, d_q), (1, d_dq)):
        fd = _central(lambda uu, k=k: sim.one_period(q, dq, uu)[k], [u], 0, 1e-2)
        np.testing.assert_allclose(got, fd, rtol=0, atol=1e-7 * np.abs(fd).max())


def test_one_period_sensitivity_only_where_it_is_the_free_map_of_a_pinocchio_arm():
    q, dq, u = np.array([0.4, 0.9]), np.array([1.0, -2.0]), np.array([10.0, 5.0])
    assert Simulator(EXACT, None, noise_sigma=0.0).setup().one_period_sensitivity(q, dq, u) is None
    table = Simulator(TWO, TableContact(height=-0.65), noise_sigma=0.0).setup()
    assert table.one_period_sensitivity(q, dq, u) is None
    pushed = Simulator(TWO, None, noise_sigma=0.0, disturbance=ForceDisturbance()).setup()
    assert pushed.one_period_sensitivity(q, dq, u) is None
    assert Simulator(TWO, None, noise_sigma=0.0).setup().one_period_sensitivity(q, dq, u) \
        is not None


# ---------------------------------------------------------------------- the skeleton, the tool
UR5 = course_robot("ur5")


@pytest.mark.parametrize("arm", [TWO, UR5], ids=["two-link", "ur5"])
def test_joint_origins_end_at_the_contact_point_and_keep_the_links_rigid(arm):
    """The last origin is the contact point; the base joint does not move; and the distance
    between consecutive origins (a rigid link) is the same in every configuration."""
    qs = _states(arm, 20, seed=11)[0]
    P = arm.joint_origins(qs)
    assert P.shape == (20, arm.n + 1, 3)
    fk = arm.forward_kinematics(qs)
    np.testing.assert_allclose(P[:, -1][:, arm.axes], fk, rtol=0, atol=1e-14)
    assert np.max(np.abs(P[:, 0] - P[0, 0])) <= 1e-15
    links = np.linalg.norm(np.diff(P, axis=1), axis=-1)
    assert np.max(np.abs(links - links[0])) <= 1e-12
    assert np.array_equal(arm.joint_origins(qs[3]), P[3])


def test_contact_rotation_is_a_rotation_whose_derivative_is_the_angular_jacobian():
    """``R`` is orthonormal with det 1, and its central-difference derivative along joint
    ``j`` is ``[a_j]x R`` with ``a_j`` the joint's world axis (the frame Jacobian's angular
    row), at random UR5 configurations."""
    for q in _states(UR5, 5, seed=12)[0]:
        R = UR5.contact_rotation(q)
        np.testing.assert_allclose(R.T @ R, np.eye(3), rtol=0, atol=1e-13)
        assert abs(np.linalg.det(R) - 1) < 1e-13
        dR = numerical_derivative(lambda x: UR5.contact_rotation(x).ravel(), q)
        axes = UR5._jacobian6(q)[3:]  # (3, n) world axes of the joints
        for j in range(UR5.n):
            a = axes[:, j]
            skew = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            np.testing.assert_allclose(dR[:, j].reshape(3, 3), skew @ R, rtol=0, atol=1e-8)


def test_the_skeletons_of_the_two_implementations_agree():
    """The thesis's arm drawn by either model: shoulder, elbow, end-effector in the plane, at
    20 random configurations (the URDF's shoulder sits at the world origin)."""
    q = _states(EXACT, 20, seed=13)[0]
    np.testing.assert_allclose(TWO.skeleton(q), EXACT.skeleton(q), rtol=0, atol=1e-14)
    assert EXACT.skeleton(q[0]).shape == (3, 2) and UR5.skeleton(q[0].tolist() * 3).shape == (7, 3)


def test_a_batch_is_computed_once_and_never_answered_from_other_numbers():
    """The workspace keeps the last batch's kinematics: asked again for the same states (the
    value, then the Jacobian, then the Hessian) it answers from it, equal to the state-by-
    state results; states changed in place or another batch are computed anew."""
    arm = course_robot("ur5")
    q = _states(arm, 8, seed=14)[0]
    one = np.array([arm.forward_kinematics(x) for x in q])
    J1 = np.array([arm.jacobian(x) for x in q])
    assert np.array_equal(arm.forward_kinematics(q), one)
    kept = arm._batch
    assert np.array_equal(arm.jacobian(q), J1) and arm._batch is kept  # the same pass
    q[3] += 0.1  # the same array, other numbers
    assert np.array_equal(arm.forward_kinematics(q)[3], arm.forward_kinematics(q[3]))
    assert arm._batch is not kept
    assert not np.array_equal(arm.forward_kinematics(q)[3], one[3])
