"""The planar two-link arm of thesis 5.2.1 (Figure 5.2): kinematics and rigid-body dynamics.

Conventions (the course's, stated here and in ``CONTRIBUTING.md``; thesis 5.2.1)
-------------------------------------------------------------------------------
* Configuration ``q = (q1, q2)`` [rad]; ``q2`` is measured relative to link 1; ``q = 0``
  points straight down; counter-clockwise is positive. Every method accepts leading batch
  dimensions: ``q`` and ``dq`` have shape ``(..., 2)``.
* The end-effector (EE) is the centre of a sphere at the tip of link 2,
  ``p(q) = (l1 sin q1 + l2 sin(q1+q2), -l1 cos q1 - l2 cos(q1+q2))`` [m].
* Gravity ``g`` acts along ``-y``. Dynamics ``M(q) ddq + F(q, dq) = u`` with ``u`` the joint
  torques [N m] and ``F = C(q, dq) dq + G(q)`` (Coriolis/centrifugal plus gravity). No friction.

Derivation (Lagrange's second method, shown step by step in ``notebooks/04_two_link_model``).
With absolute link angles ``a = q1`` and ``b = q1 + q2`` the kinetic energy is
``T = 1/2 (A da^2 + B db^2 + 2 C cos(q2) da db)`` with

* ``A = m1 c1^2 + I1 + (m2 + m_ee) l1^2``,
* ``B = m2 c2^2 + I2 + m_ee l2^2 + I_ee``,
* ``C = (m2 c2 + m_ee l2) l1``,

(``c1, c2`` the centre-of-mass distances), and the potential energy is
``V = -g (P1 cos q1 + P2 cos(q1+q2))`` with ``P1 = m1 c1 + (m2 + m_ee) l1`` and
``P2 = m2 c2 + m_ee l2``. Changing to ``(q1, q2)`` gives

    M = [[A + B + 2C cos q2, B + C cos q2], [B + C cos q2, B]],
    C(q, dq) = C sin q2 [[-dq2, -(dq1 + dq2)], [dq1, 0]],
    G = g [P1 sin q1 + P2 sin(q1+q2), P2 sin(q1+q2)].

The runtime code below is plain numpy; :mod:`acmpc_lib.arm.lagrange` redoes the derivation
symbolically and the tests compare both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from acmpc_lib.arm.model import JointLimits
from acmpc_lib.errors import ProblemDefinitionError, require_real


@dataclass(frozen=True)
class ArmParameters:
    """Physical parameters of the arm (SI units). Defaults: thesis 5.2.1 and the course's
    design notes (aluminium links, a PVC sphere as end-effector; chapter 4 compares them).

    Attributes
    ----------
    l1, l2: link lengths [m].
    link_radius: radius of the cylindrical links [m].
    m1, m2: link masses [kg] (aluminium cylinders, ~10.6 kg).
    m_ee: end-effector sphere mass [kg] (PVC, ~5.4 kg).
    r_ee: end-effector sphere radius [m].
    g: gravitational acceleration [m/s^2], acting along -y.
    com1, com2: distance of each link's centre of mass from its proximal joint [m];
        ``None`` means the middle of the link (``l/2``).
    """

    l1: float = 0.5
    l2: float = 0.5
    link_radius: float = 0.05
    m1: float = 10.6
    m2: float = 10.6
    m_ee: float = 5.4
    r_ee: float = 0.1
    g: float = 9.81
    com1: float | None = None
    com2: float | None = None

    def __post_init__(self) -> None:
        for name in ("l1", "l2", "link_radius", "m1", "m2", "r_ee", "m_ee", "g"):
            require_real(getattr(self, name), name, term="ArmParameters",
                         hint="Use SI units: metres and kilograms.")
        for name in ("l1", "l2", "link_radius", "m1", "m2", "r_ee"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ProblemDefinitionError(
                    f"{name} = {value!r} must be a positive finite number.",
                    term="ArmParameters", hint="Use SI units: metres and kilograms.")
        for name in ("m_ee", "g"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ProblemDefinitionError(
                    f"{name} = {value!r} must be a non-negative finite number.",
                    term="ArmParameters", hint="Set it to 0 to switch it off.")

    @property
    def c1(self) -> float:
        """Centre-of-mass distance of link 1 from the shoulder [m]."""
        return 0.5 * self.l1 if self.com1 is None else float(self.com1)

    @property
    def c2(self) -> float:
        """Centre-of-mass distance of link 2 from the elbow [m]."""
        return 0.5 * self.l2 if self.com2 is None else float(self.com2)

    @property
    def inertia1(self) -> float:
        """Moment of inertia of link 1 about its centre of mass [kg m^2], ``m(3r^2+l^2)/12``."""
        return self.m1 * (3 * self.link_radius**2 + self.l1**2) / 12.0

    @property
    def inertia2(self) -> float:
        """Moment of inertia of link 2 about its centre of mass [kg m^2]."""
        return self.m2 * (3 * self.link_radius**2 + self.l2**2) / 12.0

    @property
    def inertia_ee(self) -> float:
        """Moment of inertia of the EE sphere about its centre [kg m^2], ``2/5 m r^2``."""
        return 0.4 * self.m_ee * self.r_ee**2

    @property
    def total_mass(self) -> float:
        """Mass of the moving parts [kg]."""
        return self.m1 + self.m2 + self.m_ee


@dataclass(frozen=True)
class DynamicsConstants:
    """The five lumped constants of the dynamics (see the module docstring).

    ``A, B, C`` [kg m^2] build ``M(q)``; ``P1, P2`` [kg m] build the gravity torque.
    """

    A: float
    B: float
    C: float
    P1: float
    P2: float

    @classmethod
    def from_parameters(cls, p: ArmParameters) -> DynamicsConstants:
        """Lump the physical parameters."""
        return cls(
            A=p.m1 * p.c1**2 + p.inertia1 + (p.m2 + p.m_ee) * p.l1**2,
            B=p.m2 * p.c2**2 + p.inertia2 + p.m_ee * p.l2**2 + p.inertia_ee,
            C=(p.m2 * p.c2 + p.m_ee * p.l2) * p.l1,
            P1=p.m1 * p.c1 + (p.m2 + p.m_ee) * p.l1,
            P2=p.m2 * p.c2 + p.m_ee * p.l2,
        )


def _as_pair(name: str, x: np.ndarray) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != 2:
        raise ProblemDefinitionError(
            f"{name} has shape {arr.shape}; the last axis must have length 2 (joint 1, joint 2).",
            term=name, hint="Pass q as (..., 2), e.g. np.array([q1, q2]).")
    return arr


class TwoLinkArm:
    """Kinematics and dynamics of the two-link arm. All methods are batched over ``(..., 2)``.

    Implements :class:`acmpc_lib.arm.model.ArmModel` with ``n = 2`` joints and a planar
    contact point (``dim = 2``, the EE centre ``(x, y)``, ``y`` up).

    Parameters
    ----------
    params:
        Physical parameters; change a mass or a length by passing
        ``ArmParameters(m2=12.0)``.
    """

    n = 2
    dim = 2

    def __init__(self, params: ArmParameters | None = None) -> None:
        self.params = ArmParameters() if params is None else params
        self.constants = DynamicsConstants.from_parameters(self.params)

    def __repr__(self) -> str:
        return f"TwoLinkArm({self.params!r})"

    @property
    def joint_limits(self) -> JointLimits:
        """No limits: the thesis states neither joint nor torque limits (both joints turn
        freely; the plans stay within about one turn)."""
        return JointLimits.unlimited(2)

    # ------------------------------------------------------------------ kinematics
    def _angles(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = _as_pair("q", q)
        return q[..., 0], q[..., 0] + q[..., 1]

    def elbow_position(self, q: np.ndarray) -> np.ndarray:
        """Position of the elbow joint [m], ``(..., 2) -> (..., 2)``."""
        a, _ = self._angles(q)
        l1 = self.params.l1
        return np.stack([l1 * np.sin(a), -l1 * np.cos(a)], axis=-1)

    def skeleton(self, q: np.ndarray) -> np.ndarray:
        """The arm drawn as points [m]: the shoulder (the origin), the elbow and the
        end-effector centre, ``(..., 2) -> (..., 3, 2)`` (as
        :meth:`PinocchioArm.skeleton <acmpc_lib.arm.pinocchio_arm.PinocchioArm.skeleton>`)."""
        ee = self.forward_kinematics(q)
        return np.stack([np.zeros_like(ee), self.elbow_position(q), ee], axis=-2)

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """End-effector centre ``p(q)`` [m], ``(..., 2) -> (..., 2)``."""
        a, b = self._angles(q)
        l1, l2 = self.params.l1, self.params.l2
        return np.stack([l1 * np.sin(a) + l2 * np.sin(b), -l1 * np.cos(a) - l2 * np.cos(b)],
                        axis=-1)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """``J[i, j] = d p_i / d q_j`` [m/rad], ``(..., 2) -> (..., 2, 2)``."""
        a, b = self._angles(q)
        l1, l2 = self.params.l1, self.params.l2
        cb, sb = l2 * np.cos(b), l2 * np.sin(b)
        J = np.empty(a.shape + (2, 2))
        J[..., 0, 0] = l1 * np.cos(a) + cb
        J[..., 0, 1] = cb
        J[..., 1, 0] = l1 * np.sin(a) + sb
        J[..., 1, 1] = sb
        return J

    def kinematic_hessian(self, q: np.ndarray) -> np.ndarray:
        """``H[i, j, k] = d^2 p_i / dq_j dq_k`` [m/rad^2], ``(..., 2) -> (..., 2, 2, 2)``."""
        a, b = self._angles(q)
        l1, l2 = self.params.l1, self.params.l2
        sb, cb = l2 * np.sin(b), l2 * np.cos(b)
        H = np.empty(a.shape + (2, 2, 2))
        H[..., 0, 0, 0] = -l1 * np.sin(a) - sb
        H[..., 0, 0, 1] = H[..., 0, 1, 0] = H[..., 0, 1, 1] = -sb
        H[..., 1, 0, 0] = l1 * np.cos(a) + cb
        H[..., 1, 0, 1] = H[..., 1, 1, 0] = H[..., 1, 1, 1] = cb
        return H

    def jacobian_dot(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Time derivative ``dJ/dt = sum_k H[:, :, k] dq_k`` [m/s], ``-> (..., 2, 2)``."""
        dq = _as_pair("dq", dq)
        return np.einsum("...ijk,...k->...ij", self.kinematic_hessian(q), dq)

    def end_effector_velocity(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """EE centre velocity ``J(q) dq`` [m/s], ``-> (..., 2)``."""
        return np.einsum("...ij,...j->...i", self.jacobian(q), _as_pair("dq", dq))

    # ------------------------------------------------------------------ table distance
    def table_distance(self, q: np.ndarray, y_table: float) -> np.ndarray:
        """``D_c(q) = p_y(q) - y_table`` [m]; negative means the EE centre penetrates the table.

        Shape ``(..., 2) -> (...)``.
        """
        return self.forward_kinematics(q)[..., 1] - y_table

    def table_distance_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Gradient ``d D_c / dq`` [m/rad] (row 2 of ``J``), ``(..., 2) -> (..., 2)``."""
        return self.jacobian(q)[..., 1, :]

    def table_distance_hessian(self, q: np.ndarray) -> np.ndarray:
        """Hessian ``d^2 D_c / dq^2`` [m/rad^2], ``(..., 2) -> (..., 2, 2)``."""
        return self.kinematic_hessian(q)[..., 1, :, :]

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Generalised mass matrix ``M(q)`` [kg m^2], ``(..., 2) -> (..., 2, 2)``."""
        q = _as_pair("q", q)
        k = self.constants
        c2 = k.C * np.cos(q[..., 1])
        M = np.empty(q.shape[:-1] + (2, 2))
        M[..., 0, 0] = k.A + k.B + 2 * c2
        M[..., 0, 1] = M[..., 1, 0] = k.B + c2
        M[..., 1, 1] = k.B
        return M

    def coriolis_matrix(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Coriolis matrix ``C(q, dq)`` [kg m^2/s] from Christoffel symbols, ``-> (..., 2, 2)``.

        With this choice ``dM/dt - 2 C`` is skew-symmetric (passivity).
        """
        q, dq = _as_pair("q", q), _as_pair("dq", dq)
        h = self.constants.C * np.sin(q[..., 1])
        Cm = np.empty(np.broadcast_shapes(q.shape, dq.shape)[:-1] + (2, 2))
        Cm[..., 0, 0] = -h * dq[..., 1]
        Cm[..., 0, 1] = -h * (dq[..., 0] + dq[..., 1])
        Cm[..., 1, 0] = h * dq[..., 0]
        Cm[..., 1, 1] = 0.0
        return Cm

    def mass_matrix_dot(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Time derivative ``dM/dt`` [kg m^2/s], ``-> (..., 2, 2)``."""
        q, dq = _as_pair("q", q), _as_pair("dq", dq)
        d = -self.constants.C * np.sin(q[..., 1]) * dq[..., 1]
        Md = np.empty(d.shape + (2, 2))
        Md[..., 0, 0] = 2 * d
        Md[..., 0, 1] = Md[..., 1, 0] = d
        Md[..., 1, 1] = 0.0
        return Md

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torque ``G(q) = dV/dq`` [N m], ``(..., 2) -> (..., 2)``."""
        a, b = self._angles(q)
        k, g = self.constants, self.params.g
        g2 = g * k.P2 * np.sin(b)
        return np.stack([g * k.P1 * np.sin(a) + g2, g2], axis=-1)

    def bias(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``F(q, dq) = C(q, dq) dq + G(q)`` [N m], ``-> (..., 2)``."""
        q, dq = _as_pair("q", q), _as_pair("dq", dq)
        h = self.constants.C * np.sin(q[..., 1])
        d1, d2 = dq[..., 0], dq[..., 1]
        cor = np.stack([-h * (2 * d1 * d2 + d2 * d2), h * d1 * d1], axis=-1)
        return cor + self.gravity(q)

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, u: np.ndarray,
                         f_ext: np.ndarray | None = None) -> np.ndarray:
        """Joint accelerations ``ddq = M^-1 (u + J^T f_ext - F)`` [rad/s^2], ``-> (..., 2)``.

        ``u``: joint torques [N m] ``(..., 2)``; ``f_ext``: Cartesian force on the EE centre [N]
        ``(..., 2)`` or ``None``.
        """
        q, dq, u = _as_pair("q", q), _as_pair("dq", dq), _as_pair("u", u)
        rhs = u - self.bias(q, dq)
        if f_ext is not None:
            rhs = rhs + np.einsum("...ji,...j->...i", self.jacobian(q), _as_pair("f_ext", f_ext))
        M = self.mass_matrix(q)
        det = M[..., 0, 0] * M[..., 1, 1] - M[..., 0, 1] ** 2
        r1, r2 = rhs[..., 0], rhs[..., 1]
        return np.stack([(M[..., 1, 1] * r1 - M[..., 0, 1] * r2) / det,
                         (M[..., 0, 0] * r2 - M[..., 0, 1] * r1) / det], axis=-1)

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Joint torques ``u = M(q) ddq + F(q, dq)`` [N m], ``-> (..., 2)``."""
        ddq = _as_pair("ddq", ddq)
        return np.einsum("...ij,...j->...i", self.mass_matrix(q), ddq) + self.bias(q, dq)

    # ------------------------------------------------------------------ energy
    def kinetic_energy(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``T = 1/2 dq^T M(q) dq`` [J], ``-> (...)``."""
        dq = _as_pair("dq", dq)
        return 0.5 * np.einsum("...i,...ij,...j->...", dq, self.mass_matrix(q), dq)

    def potential_energy(self, q: np.ndarray) -> np.ndarray:
        """Gravitational energy ``V = -g (P1 cos q1 + P2 cos(q1+q2))`` [J] (zero at the
        shoulder height), ``-> (...)``."""
        a, b = self._angles(q)
        k = self.constants
        return -self.params.g * (k.P1 * np.cos(a) + k.P2 * np.cos(b))

    def energy(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Total mechanical energy ``T + V`` [J], ``-> (...)``."""
        return self.kinetic_energy(q, dq) + self.potential_energy(q)

    def static_torque(self, q: np.ndarray, f_ee: np.ndarray | None = None) -> np.ndarray:
        """Torque that holds the arm at rest at ``q`` while the environment pushes the EE
        with the Cartesian force ``f_ee`` [N]: ``u = G(q) - J^T f_ee`` [N m], ``-> (..., 2)``."""
        u = self.gravity(q)
        if f_ee is not None:
            u = u - np.einsum("...ji,...j->...i", self.jacobian(q), _as_pair("f_ee", f_ee))
        return u
