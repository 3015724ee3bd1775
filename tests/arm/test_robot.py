"""Math checks of the two-link arm: derivatives vs finite differences, dynamics vs physics."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.arm.robot import ArmParameters, TwoLinkArm
from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.komo.finite_differences import numerical_derivative

RNG = np.random.default_rng(4)
ARM = TwoLinkArm()
Q = RNG.uniform(-np.pi, np.pi, size=(20, 2))
DQ = RNG.normal(0.0, 3.0, size=(20, 2))


def test_forward_kinematics_geometry():
    # q = 0 hangs straight down; the EE is at distance l1 + l2 below the shoulder.
    p = ARM.forward_kinematics(np.zeros(2))
    assert np.allclose(p, [0.0, -(ARM.params.l1 + ARM.params.l2)])
    # the elbow-to-EE distance is l2 and shoulder-to-elbow is l1 for any q
    e = ARM.elbow_position(Q)
    assert np.allclose(np.linalg.norm(e, axis=-1), ARM.params.l1)
    assert np.allclose(np.linalg.norm(ARM.forward_kinematics(Q) - e, axis=-1), ARM.params.l2)
    # counter-clockwise positive: a small positive q1 moves the hanging EE towards +x
    assert ARM.forward_kinematics(np.array([0.1, 0.0]))[0] > 0


def test_batched_shapes():
    q = RNG.normal(size=(3, 4, 2))
    assert ARM.forward_kinematics(q).shape == (3, 4, 2)
    assert ARM.jacobian(q).shape == (3, 4, 2, 2)
    assert ARM.kinematic_hessian(q).shape == (3, 4, 2, 2, 2)
    assert ARM.mass_matrix(q).shape == (3, 4, 2, 2)
    assert ARM.bias(q, q).shape == (3, 4, 2)
    assert ARM.table_distance(q, -0.65).shape == (3, 4)
    assert ARM.table_distance_hessian(q).shape == (3, 4, 2, 2)


@pytest.mark.parametrize("i", range(5))
def test_jacobian_and_hessian_vs_finite_differences(i):
    q = Q[i]
    J_fd = numerical_derivative(ARM.forward_kinematics, q)
    assert np.allclose(ARM.jacobian(q), J_fd, atol=1e-8)
    H_fd = numerical_derivative(lambda x: ARM.jacobian(x).ravel(), q).reshape(2, 2, 2)
    assert np.allclose(ARM.kinematic_hessian(q), H_fd, atol=1e-7)
    # dJ/dt along a direction dq
    Jd_fd = numerical_derivative(lambda s: ARM.jacobian(q + s * DQ[i]).ravel(), np.zeros(1))
    assert np.allclose(ARM.jacobian_dot(q, DQ[i]).ravel(), Jd_fd[:, 0], atol=1e-6)


@pytest.mark.parametrize("i", range(5))
def test_table_distance_derivatives_vs_finite_differences(i):
    q, y = Q[i], -0.65
    g_fd = numerical_derivative(lambda x: ARM.table_distance(x, y), q)[0]
    assert np.allclose(ARM.table_distance_jacobian(q), g_fd, atol=1e-8)
    H_fd = numerical_derivative(ARM.table_distance_jacobian, q)
    assert np.allclose(ARM.table_distance_hessian(q), H_fd, atol=1e-7)
    assert np.isclose(ARM.table_distance(q, y), ARM.forward_kinematics(q)[1] - y)


def test_mass_matrix_symmetric_positive_definite():
    q = RNG.uniform(-10, 10, size=(500, 2))
    M = ARM.mass_matrix(q)
    assert np.allclose(M, np.swapaxes(M, -1, -2))
    assert np.all(np.linalg.eigvalsh(M) > 0)


def test_mass_matrix_dot_vs_finite_differences_and_skew_symmetry():
    for q, dq in zip(Q[:5], DQ[:5], strict=True):
        Md_fd = numerical_derivative(lambda s, q=q, dq=dq: ARM.mass_matrix(q + s * dq).ravel(),
                                     np.zeros(1))[:, 0].reshape(2, 2)
        Md = ARM.mass_matrix_dot(q, dq)
        assert np.allclose(Md, Md_fd, atol=1e-6)
        N = Md - 2 * ARM.coriolis_matrix(q, dq)
        assert np.allclose(N, -N.T, atol=1e-10)
        # passivity: dq^T (dM - 2C) dq = 0 for any dq
        assert abs(dq @ N @ dq) < 1e-9


def test_bias_is_coriolis_times_velocity_plus_gravity_from_potential():
    F = ARM.bias(Q, DQ)
    C = ARM.coriolis_matrix(Q, DQ)
    assert np.allclose(F, np.einsum("...ij,...j->...i", C, DQ) + ARM.gravity(Q))
    for q in Q[:5]:
        G_fd = numerical_derivative(ARM.potential_energy, q)[0]
        assert np.allclose(ARM.gravity(q), G_fd, atol=1e-6)


def test_power_balance_dE_dt_equals_u_dot_dq():
    # d/dt (T + V) = dq^T u for the frictionless arm: an independent check of M, C, G together
    u = RNG.normal(0, 50, size=Q.shape)
    ddq = ARM.forward_dynamics(Q, DQ, u)
    h = 1e-6
    for i in range(5):
        q, dq, dd = Q[i], DQ[i], ddq[i]
        dE = (ARM.energy(q + h * dq, dq + h * dd) - ARM.energy(q - h * dq, dq - h * dd)) / (2 * h)
        assert np.isclose(dE, dq @ u[i], rtol=1e-5, atol=1e-5)


def test_forward_inverse_dynamics_roundtrip_and_external_force():
    u = RNG.normal(0, 50, size=Q.shape)
    f = RNG.normal(0, 100, size=Q.shape)
    ddq = ARM.forward_dynamics(Q, DQ, u, f_ext=f)
    tau_f = np.einsum("...ji,...j->...i", ARM.jacobian(Q), f)
    assert np.allclose(ARM.inverse_dynamics(Q, DQ, ddq), u + tau_f)
    assert np.allclose(ddq, np.linalg.solve(ARM.mass_matrix(Q), (u + tau_f - ARM.bias(Q, DQ))[
        ..., None])[..., 0])


def test_lagrange_derivation_matches_numpy():
    from acmpc_lib.arm.lagrange import derive_two_link

    params = ArmParameters(m2=7.0, l1=0.4, m_ee=2.0)
    sym = derive_two_link(params)
    arm = TwoLinkArm(params)
    for q, dq in zip(Q[:4], DQ[:4], strict=True):
        assert np.allclose(sym.mass_matrix(q), arm.mass_matrix(q))
        assert np.allclose(sym.bias(q, dq), arm.bias(q, dq))
        assert np.isclose(sym.energy(q, dq), arm.energy(q, dq))


def test_parameters_validated_and_changeable():
    with pytest.raises(ProblemDefinitionError, match="m1"):
        ArmParameters(m1=-1.0)
    with pytest.raises(ProblemDefinitionError, match="last axis"):
        ARM.forward_kinematics(np.zeros(3))
    heavy = TwoLinkArm(ArmParameters(m2=20.0))
    assert np.all(np.linalg.eigvalsh(heavy.mass_matrix(Q) - ARM.mass_matrix(Q)) > -1e-12)
