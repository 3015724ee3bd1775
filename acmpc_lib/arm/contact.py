"""The table as a penalty contact: a spring-damper along the normal at the end-effector centre.

The table surface (for the EE centre) is the line ``y = height``; its normal is ``+y``. (For
any :class:`~acmpc_lib.arm.model.ArmModel` ``y`` is the last, upward coordinate of the contact
point: ``z`` of a 3-D arm.) With the signed distance ``D = p_y(q) - height`` (negative =
penetration) and its rate ``dD/dt = J_y(q) dq``, the normal force while penetrating is

    f_raw = -k D - d dD/dt          (D < 0; zero otherwise)

the thesis's raw spring + damper force. It can be negative (the table *pulls*) when the EE
moves outwards close to the surface, which is where the negative peaks of thesis Fig. 5.9 come
from. ``clamp=True`` applies ``max(f_raw, 0)`` instead. The force acts on the EE along ``+y``,
so the joint torque is ``J^T (0, f) = f * dD/dq``.

Constants (our choice; the thesis does not state them). ``k = 2e6 N/m`` makes the table stiff:
6 kN (the order of the thesis's contact forces) sink the EE only 3 mm into it. Along the table
normal the arm reacts with an effective mass ``m_eff = 1 / (g^T M^-1 g)`` of 9-22 kg
(``g = dD/dq``), so the contact mode has ``omega = sqrt(k / m_eff) <= 470 rad/s``; with the
damper, RK4 stays stable up to a step of 5.7 ms (light pose) to 9.4 ms (heavy pose), and at the
1 ms substep ``omega h < 0.5`` (about 14 steps per contact oscillation). A single 10 ms step per
control period is unstable in every pose. ``d = 4000 N s/m`` gives a damping
ratio ``d / (2 sqrt(k m_eff))`` of 0.3-0.45. :func:`stable_step_size` computes the bound for any
constants.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from acmpc_lib.arm.model import ArmModel
from acmpc_lib.errors import ProblemDefinitionError

DEFAULT_STIFFNESS = 2.0e6
"""Default table stiffness [N/m]."""
DEFAULT_DAMPING = 4.0e3
"""Default table damping [N s/m]."""


@dataclass(frozen=True)
class TableContact:
    """Spring-damper table contact at the EE centre.

    Attributes
    ----------
    height: table surface height for the EE centre [m] (the simulator's table; the
        controller's table is a separate parameter of the task).
    stiffness: spring constant ``k`` [N/m].
    damping: damper constant ``d`` [N s/m].
    clamp: ``False`` = the thesis's raw force (can be negative), ``True`` = ``max(f, 0)``.
    """

    height: float = -0.65
    stiffness: float = DEFAULT_STIFFNESS
    damping: float = DEFAULT_DAMPING
    clamp: bool = False

    def __post_init__(self) -> None:
        if not np.isfinite(self.height):
            raise ProblemDefinitionError(f"height = {self.height!r} is not finite.",
                                         term="TableContact", hint="Give the table height in m.")
        for name in ("stiffness", "damping"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ProblemDefinitionError(
                    f"{name} = {value!r} must be non-negative.", term="TableContact",
                    hint="A negative spring or damper would inject energy.")

    def raw_force(self, distance: np.ndarray, normal_velocity: np.ndarray) -> np.ndarray:
        """The unclamped spring-damper force [N] along ``+y`` (zero without penetration)."""
        distance = np.asarray(distance, dtype=float)
        f = -self.stiffness * distance - self.damping * np.asarray(normal_velocity, dtype=float)
        return np.where(distance < 0.0, f, 0.0)

    def normal_force(self, distance: np.ndarray, normal_velocity: np.ndarray) -> np.ndarray:
        """The force [N] the table applies along ``+y``; shapes broadcast, ``-> (...)``.

        ``distance`` = ``D`` [m] (negative = penetration), ``normal_velocity`` = ``dD/dt``
        [m/s]. Clamped at zero when ``clamp`` is set.
        """
        f = self.raw_force(distance, normal_velocity)
        return np.maximum(f, 0.0) if self.clamp else f

    def generalized_force(self, arm: ArmModel, q: np.ndarray,
                          dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint torques of the contact ``(..., n)`` [N m] and the normal force ``(...)`` [N]."""
        grad = arm.table_distance_jacobian(q)
        dist = arm.table_distance(q, self.height)
        vel = np.einsum("...i,...i->...", grad, np.asarray(dq, dtype=float))
        f = self.normal_force(dist, vel)
        return f[..., None] * grad, f


def effective_mass(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """Mass [kg] the EE shows along the table normal, ``1 / (g^T M(q)^-1 g)``, ``-> (...)``."""
    g = arm.table_distance_jacobian(q)
    Mi_g = np.linalg.solve(arm.mass_matrix(q), g[..., None])[..., 0]
    return 1.0 / np.einsum("...i,...i->...", g, Mi_g)


def contact_eigenvalues(arm: ArmModel, q: np.ndarray, contact: TableContact) -> np.ndarray:
    """Eigenvalues [1/s] of the linearised contact mode ``m_eff s'' + d s' + k s = 0``.

    Returns a complex array ``(..., 2)``.
    """
    m = effective_mass(arm, q)
    disc = np.asarray(contact.damping**2 - 4 * m * contact.stiffness, dtype=complex)
    root = np.sqrt(disc)
    return np.stack([(-contact.damping + root) / (2 * m), (-contact.damping - root) / (2 * m)],
                    axis=-1)


def rk4_amplification(z: np.ndarray) -> np.ndarray:
    """RK4 stability polynomial ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24`` (``z = h lambda``)."""
    z = np.asarray(z, dtype=complex)
    return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24


def stable_step_size(arm: ArmModel, q: np.ndarray, contact: TableContact,
                     h_max: float = 1.0) -> float:
    """Largest RK4 step [s] for which the linearised contact mode at ``q`` does not grow.

    Scans ``h`` on a fine logarithmic grid up to ``h_max`` and refines the first crossing of
    ``|R(h lambda)| = 1`` by bisection. Gravity and Coriolis terms are slow compared with the
    contact mode and are left out.
    """
    lam = np.ravel(contact_eigenvalues(arm, np.asarray(q, dtype=float), contact))

    def stable(h: float) -> bool:
        return bool(np.all(np.abs(rk4_amplification(h * lam)) <= 1.0 + 1e-12))

    grid = np.geomspace(1e-7, h_max, 400)
    ok = np.all(np.abs(rk4_amplification(grid[:, None] * lam[None, :])) <= 1.0 + 1e-12, axis=1)
    if ok.all():
        return float(h_max)
    first_bad = int(np.argmin(ok))
    if first_bad == 0:
        return 0.0
    lo, hi = grid[first_bad - 1], grid[first_bad]
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return float(lo)
