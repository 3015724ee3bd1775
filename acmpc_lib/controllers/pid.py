"""The joint-space PID baseline of thesis 5.2.4 (scenario 3).

The PID stabilises the error between the plan and the measured state, joint by joint, on
top of the plan's own feed-forward torque:

    u_t = u*_t + K_p e_t + K_d de_t + K_i sum_{s<=t} e_s tau,
    e_t = x*_{t-1} - q(t tau),   de_t = (x*_{t-1} - x*_{t-2}) / tau - dq(t tau),

where ``x*_{t-1}`` is where the plan is at time ``t tau`` (``x*_{-1}``, ``x*_{-2}`` are the
plan's prefix), its backward-difference velocity is the plan's velocity, and ``u*_t`` is the
torque that moves the *plan* from ``x*_{t-2}, x*_{t-1}`` to ``x*_t`` in one period (3.1.1).
Without noise and disturbance and with an exact model, ``e = 0`` and the PID reproduces the
plan exactly; every deviation is pulled back to the plan whatever the task would prefer.

Gains (:meth:`PIDGains.stiff`): each joint is treated as a decoupled inertia ``m_i`` (the
diagonal of the mass matrix at the plan's start), and the gains place the error dynamics
``m_i e'' + K_d e' + K_p e = 0`` at natural frequency ``omega`` with damping ``zeta``:
``K_p = m_i omega^2``, ``K_d = 2 zeta omega m_i``, ``K_i = K_p / T_i``. The default
``omega = 2 pi 5 Hz = 31.4 rad/s`` and ``zeta = 1`` bring an error back within about
``4.7 / omega = 0.15 s``, several times faster than the 0.5 s task; this is what makes the
PID "stiff": it behaves like a strong spring towards the planned positions, exactly what a
compliant controller should not do. ``omega tau = 0.31`` keeps the 10 ms zero-order hold
well inside its stability margin.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from acmpc_lib.controllers.base import StepStats
from acmpc_lib.errors import ProblemDefinitionError


@dataclass(frozen=True)
class PIDGains:
    """Diagonal joint-space gains.

    Attributes
    ----------
    kp: ``(n,)`` proportional gains [N m / rad].
    kd: ``(n,)`` derivative gains [N m s / rad].
    ki: ``(n,)`` integral gains [N m / (rad s)].
    """

    kp: np.ndarray
    kd: np.ndarray
    ki: np.ndarray

    @classmethod
    def stiff(cls, inertia: np.ndarray, omega: float = 2 * np.pi * 5.0, zeta: float = 1.0,
              integral_time: float = 0.2) -> PIDGains:
        """Gains placing each joint's error dynamics at ``omega`` [rad/s], damping ``zeta``.

        ``inertia``: ``(n,)`` joint inertias [kg m^2] (e.g. ``diag M(q*_{-1})``);
        ``integral_time`` ``T_i`` [s] (``K_i = K_p / T_i``; ``inf`` switches it off).
        """
        m = np.asarray(inertia, dtype=float).ravel()
        if np.any(~np.isfinite(m)) or np.any(m <= 0):
            raise ProblemDefinitionError(f"joint inertias must be positive, got {m}.",
                                         term="pid", hint="pass diag(M(q)) of the arm.")
        if omega <= 0 or zeta < 0 or integral_time <= 0:
            raise ProblemDefinitionError(
                f"need omega > 0, zeta >= 0, integral_time > 0; got {omega}, {zeta}, "
                f"{integral_time}.", term="pid", hint="e.g. omega=31.4, zeta=1, T_i=0.2.")
        kp = m * omega**2
        return cls(kp=kp, kd=2.0 * zeta * omega * m, ki=kp / integral_time)

    def scaled(self, factor: float) -> PIDGains:
        """All gains multiplied by ``factor`` (a softer or stiffer PID)."""
        return PIDGains(self.kp * factor, self.kd * factor, self.ki * factor)


class PIDController:
    """Joint-space PID around the plan with the plan's feed-forward torque.

    Parameters
    ----------
    reference: ``(T + 1, n)`` planned positions at the control instants ``t tau``,
        ``t = 0 .. T`` (row ``t`` is ``x*_{t-1}``) [rad].
    reference_velocity: ``(T + 1, n)`` planned velocities there [rad/s].
    feedforward: ``(T, n)`` the plan's torques ``u*_t`` [N m].
    gains: :class:`PIDGains`.
    tau: control period [s].
    name: label in results.
    """

    def __init__(self, reference: np.ndarray, reference_velocity: np.ndarray,
                 feedforward: np.ndarray, gains: PIDGains, tau: float, *,
                 name: str = "pid") -> None:
        self.reference = np.asarray(reference, dtype=float)
        self.reference_velocity = np.asarray(reference_velocity, dtype=float)
        self.feedforward = np.asarray(feedforward, dtype=float)
        T1, n = self.reference.shape
        if self.reference_velocity.shape != (T1, n) or self.feedforward.shape != (T1 - 1, n):
            raise ProblemDefinitionError(
                f"reference {self.reference.shape}, velocity {self.reference_velocity.shape} "
                f"and feed-forward {self.feedforward.shape} do not match: need (T+1, n), "
                "(T+1, n) and (T, n).", term="pid",
                hint="build the PID with PIDController.from_plan(...).")
        for g in (gains.kp, gains.kd, gains.ki):
            if np.shape(g) != (n,):
                raise ProblemDefinitionError(f"gains must have shape ({n},).", term="pid")
        self.gains = gains
        self.tau = float(tau)
        self.name = name
        self._integral = np.zeros(n)
        self._stats = StepStats(status="pid")

    @classmethod
    def from_plan(cls, arm, plan_x: np.ndarray, prefix: np.ndarray, tau: float,
                  gains: PIDGains | None = None, *, name: str = "pid") -> PIDController:
        """Reference, velocity and feed-forward from a planned trajectory.

        ``plan_x``: ``(T, n)`` plan ``x*_{0:T-1}``; ``prefix``: ``(2, n)`` ``x*_{-2}, x*_{-1}``.
        ``arm`` supplies the inverse dynamics (through :mod:`acmpc_lib.transcription`) and,
        when ``gains`` is ``None``, the inertia for :meth:`PIDGains.stiff`.
        """
        from acmpc_lib.transcription import torque_for_next_position

        ext = np.vstack([np.asarray(prefix, float), np.asarray(plan_x, float)])
        reference = ext[1:]  # x*_{t-1}, t = 0 .. T
        velocity = (ext[1:] - ext[:-1]) / tau
        T = len(plan_x)
        ff = np.array([torque_for_next_position(arm, reference[t], velocity[t],
                                                reference[t + 1], tau) for t in range(T)])
        if gains is None:
            gains = PIDGains.stiff(np.diag(arm.mass_matrix(reference[0])))
        return cls(reference, velocity, ff, gains, tau, name=name)

    @property
    def stats(self) -> StepStats:
        return self._stats

    def setup(self) -> None:
        """Nothing to prepare."""

    def reset(self) -> None:
        """Clear the integrator."""
        self._integral = np.zeros_like(self._integral)
        self._stats = StepStats(status="pid")

    def make_step(self, t: int, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Torque ``(n,)`` [N m] at control step ``t`` (see module docstring)."""
        start = time.perf_counter()
        if not 0 <= t < len(self.feedforward):
            raise ProblemDefinitionError(
                f"control step outside [0, {len(self.feedforward) - 1}].", term="pid",
                time_step=t)
        e = self.reference[t] - np.asarray(q, float)
        de = self.reference_velocity[t] - np.asarray(dq, float)
        self._integral = self._integral + e * self.tau
        g = self.gains
        u = self.feedforward[t] + g.kp * e + g.kd * de + g.ki * self._integral
        self._stats = StepStats(status="pid", solve_time_s=time.perf_counter() - start)
        return u
