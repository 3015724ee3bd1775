"""The arm protocol: what the stages above ``arm/`` may ask of a robot model.

Two implementations satisfy it: the exact planar two-link arm
(:class:`acmpc_lib.arm.robot.TwoLinkArm`, thesis 5.2.1) and a model built by pinocchio from
any URDF of a serial arm (:class:`acmpc_lib.arm.pinocchio_arm.PinocchioArm`). Like
Crocoddyl's action models over pinocchio's ``Model``/``Data``, a model here is its constant
description plus a workspace that the instance owns; nothing is cached at module level.

Conventions every implementation follows
----------------------------------------
* ``n`` joints, configuration ``q`` [rad] ``(..., n)`` (one angle per revolute joint, each
  measured relative to its parent link), velocities ``dq`` [rad/s] ``(..., n)``, torques
  ``u`` [N m] ``(..., n)``. Every method accepts leading batch dimensions ``...``.
* The *contact point* (the end-effector centre of the thesis) lives in a space of ``dim``
  coordinates, 2 (a planar arm, ``(x, y)``) or 3 (``(x, y, z)``), and **its last coordinate
  points up**, against gravity. The table is the plane ``p[-1] = height`` and its normal is
  the last axis: ``table_distance(q, height) = p(q)[..., -1] - height`` (negative =
  penetration). For the two-link arm that is the thesis's ``D_c = p_y - y_table``.
* The contact point is the *centre* of the end-effector's contact geometry (the thesis's
  sphere), and every table height in the library is the height of that centre at contact
  (the table surface plus the sphere's radius). So no stage needs a radius or an offset and
  the protocol has none: a model's contact description is its contact point alone. Only
  drawings use a radius (the two-link model's ``params.r_ee``); a URDF arm puts the contact
  frame at the centre of its tool's sphere (``data/robots/*.urdf``, frame ``ee``).
* Dynamics ``M(q) ddq + F(q, dq) = u + J(q)^T f_ext`` with ``F = C(q, dq) dq + G(q)``
  (Coriolis/centrifugal plus gravity), ``f_ext`` a force [N] ``(..., dim)`` on the contact
  point. No joint friction.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from acmpc_lib.errors import ProblemDefinitionError


@dataclass(frozen=True)
class JointLimits:
    """Position and torque limits of the ``n`` joints.

    Attributes
    ----------
    lower, upper: ``(n,)`` joint-angle limits [rad]; ``-inf``/``+inf`` where a joint has none.
    torque: ``(n,)`` largest torque magnitude [N m] per joint, or ``None`` when the model
        states none. Information only: no stage clips a torque to it.
    """

    lower: np.ndarray
    upper: np.ndarray
    torque: np.ndarray | None = None

    def __post_init__(self) -> None:
        lower = np.asarray(self.lower, dtype=float)
        upper = np.asarray(self.upper, dtype=float)
        if lower.ndim != 1 or lower.shape != upper.shape:
            raise ProblemDefinitionError(
                f"lower {lower.shape} and upper {upper.shape} must be vectors of one length.",
                term="JointLimits", hint="give one limit per joint.")
        if np.any(np.isnan(lower)) or np.any(np.isnan(upper)) or np.any(lower > upper):
            raise ProblemDefinitionError(
                f"joint limits lower={lower.tolist()} upper={upper.tolist()} must satisfy "
                "lower <= upper (no NaN).", term="JointLimits",
                hint="use -inf/+inf for a joint without a limit.")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        if self.torque is not None:
            torque = np.asarray(self.torque, dtype=float)
            if torque.shape != lower.shape or np.any(np.isnan(torque)) or np.any(torque <= 0):
                raise ProblemDefinitionError(
                    f"torque limits {torque.tolist()} must be positive, one per joint.",
                    term="JointLimits", hint="pass torque=None when the model has none.")
            object.__setattr__(self, "torque", torque)

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.lower.shape[0])

    @classmethod
    def unlimited(cls, n: int) -> JointLimits:
        """No position limit and no torque limit on any of ``n`` joints."""
        return cls(lower=np.full(n, -np.inf), upper=np.full(n, np.inf), torque=None)

    def violation(self, q: np.ndarray) -> np.ndarray:
        """How far ``q`` ``(..., n)`` [rad] lies outside the limits, ``(..., n)`` [rad] (>= 0)."""
        q = np.asarray(q, dtype=float)
        return np.maximum(self.lower - q, 0.0) + np.maximum(q - self.upper, 0.0)


@runtime_checkable
class ArmModel(Protocol):
    """A serial arm as the stages above ``arm/`` see it (conventions: module docstring).

    Attributes
    ----------
    n: number of joints (the length of ``q``).
    dim: dimension of the contact point's space, 2 or 3; its last axis points up.
    joint_limits: :class:`JointLimits` (position limits [rad], torque limits [N m] or None).

    Methods (shapes for one state; each accepts leading batch dimensions ``...``)
    -------
    mass_matrix(q): ``M(q)`` [kg m^2] ``(n,) -> (n, n)``, symmetric positive definite.
    bias(q, dq): ``F(q, dq) = C(q, dq) dq + G(q)`` [N m] ``-> (n,)``; equal to the inverse
        dynamics at zero acceleration.
    gravity(q): ``G(q) = dV/dq`` [N m] ``(n,) -> (n,)``.
    forward_kinematics(q): the contact point ``p(q)`` [m] ``(n,) -> (dim,)``.
    jacobian(q): ``J[i, j] = d p_i / d q_j`` [m/rad] ``(n,) -> (dim, n)``.
    kinematic_hessian(q): ``H[i, j, k] = d^2 p_i / dq_j dq_k`` [m/rad^2] ``-> (dim, n, n)``.
    forward_dynamics(q, dq, u, f_ext=None): ``ddq = M^-1 (u + J^T f_ext - F)`` [rad/s^2]
        ``-> (n,)``; ``f_ext`` [N] ``(dim,)`` on the contact point.
    inverse_dynamics(q, dq, ddq): ``u = M ddq + F`` [N m] ``-> (n,)``.
    kinetic_energy(q, dq), potential_energy(q), energy(q, dq): [J] ``-> ()``; the
        potential's zero is the model's own (only differences matter).
    table_distance(q, height): ``p(q)[-1] - height`` [m] ``-> ()``.
    table_distance_jacobian(q): its gradient ``J[-1]`` [m/rad] ``-> (n,)``.
    table_distance_hessian(q): its Hessian ``H[-1]`` [m/rad^2] ``-> (n, n)``.
    """

    n: int
    dim: int

    @property
    def joint_limits(self) -> JointLimits: ...

    def mass_matrix(self, q: np.ndarray) -> np.ndarray: ...

    def bias(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray: ...

    def gravity(self, q: np.ndarray) -> np.ndarray: ...

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray: ...

    def jacobian(self, q: np.ndarray) -> np.ndarray: ...

    def kinematic_hessian(self, q: np.ndarray) -> np.ndarray: ...

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, u: np.ndarray,
                         f_ext: np.ndarray | None = None) -> np.ndarray: ...

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray: ...

    def kinetic_energy(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray: ...

    def potential_energy(self, q: np.ndarray) -> np.ndarray: ...

    def energy(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray: ...

    def table_distance(self, q: np.ndarray, height: float) -> np.ndarray: ...

    def table_distance_jacobian(self, q: np.ndarray) -> np.ndarray: ...

    def table_distance_hessian(self, q: np.ndarray) -> np.ndarray: ...


def check_vector(name: str, x: np.ndarray, n: int, *, model: str) -> np.ndarray:
    """``x`` as a float array whose last axis has length ``n`` (a joint or point vector).

    Raises :class:`ProblemDefinitionError` naming ``name`` and the model otherwise.
    """
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != n:
        raise ProblemDefinitionError(
            f"{name} has shape {arr.shape}; the last axis must have length {n} for {model}.",
            term=name, hint=f"pass {name} as (..., {n}).")
    return arr
