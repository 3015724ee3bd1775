"""The joint-space PID baseline of thesis 5.2.4 (scenario 3).

The PID stabilises the error between the plan and the measured state, joint by joint, on
top of the plan's own feed-forward torque:

    u_t = u*_t + K_p e_t + K_d de_t + K_i sum_{s<=t} e_s tau,
    e_t = x*_{t-1} - q(t tau),   de_t = (x*_t - x*_{t-2}) / (2 tau) - dq(t tau),

where ``x*_{t-1}`` is where the plan is at time ``t tau`` (``x*_{-1}``, ``x*_{-2}`` are the
plan's prefix), the central difference is the velocity of the smooth curve through the
planned points (the backward difference lags by ``tau/2``: with the plan's accelerations of
a few hundred rad/s^2 that bias alone would make the derivative term hold the arm 0.03-0.1
rad off the plan), and ``u*_t`` is the
torque that moves the *plan* from ``x*_{t-2}, x*_{t-1}`` to ``x*_t`` in one period (3.1.1).
Without noise and disturbance and with an exact model, ``e = 0`` and the PID reproduces the
plan exactly; every deviation is pulled back to the plan whatever the task would prefer.

Gains. The two joints are strongly coupled (at the stretched start the elbow alone
behaves like an inertia of only 0.3 kg m^2 because the shoulder swings with it), so diagonal
gains tuned per joint are easily unstable. The gains are therefore matrices scheduled with
the *plan's* mass matrix ``M_t = M(x*_{t-1})``:

    K_p = omega^2 M_t,   K_d = 2 zeta omega M_t,   K_i = omega^2 M_t / T_i,

so that, to first order, every joint-space error obeys the same decoupled dynamics
``e'' + 2 zeta omega e' + omega^2 e = 0`` (plus the integral). The default
``omega = 2 pi 5 Hz = 31.4 rad/s``, ``zeta = 1`` and ``T_i = 1 s`` bring an error back
within about ``4.7 / omega = 0.15 s``, several times faster than the 0.5 s task: the PID is a
*stiff* spring (``K_p`` is about 12 kN m/rad at the shoulder) towards the planned positions,
whatever the task would prefer. ``omega tau = 0.31`` keeps the 10 ms zero-order hold well
inside its stability margin (the discrete loop's spectral radius is about 0.9).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from acmpc_lib.controllers.base import StepStats
from acmpc_lib.errors import ProblemDefinitionError


@dataclass(frozen=True)
class PIDGains:
    """Gains as error dynamics: natural frequency, damping ratio, integral time.

    Attributes
    ----------
    omega: natural frequency of the joint-space error dynamics [rad/s].
    zeta: damping ratio (1 = critically damped).
    integral_time: ``T_i`` [s]; ``inf`` switches the integral off.
    """

    omega: float = 2 * np.pi * 5.0
    zeta: float = 1.0
    integral_time: float = 1.0

    def __post_init__(self) -> None:
        if not (self.omega > 0 and self.zeta >= 0 and self.integral_time > 0):
            raise ProblemDefinitionError(
                f"need omega > 0, zeta >= 0, integral_time > 0; got {self.omega}, "
                f"{self.zeta}, {self.integral_time}.", term="pid",
                hint="e.g. omega=31.4 rad/s, zeta=1, integral_time=1 s.")

    def matrices(self, mass_matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``K_p`` [N m/rad], ``K_d`` [N m s/rad], ``K_i`` [N m/(rad s)] for ``M`` ``(n, n)``."""
        M = np.asarray(mass_matrix, float)
        w2 = self.omega**2
        return w2 * M, 2.0 * self.zeta * self.omega * M, (w2 / self.integral_time) * M


class PIDController:
    """Joint-space PID around the plan with the plan's feed-forward torque.

    Parameters
    ----------
    reference: ``(T + 1, n)`` planned positions at the control instants ``t tau``,
        ``t = 0 .. T`` (row ``t`` is ``x*_{t-1}``) [rad].
    reference_velocity: ``(T + 1, n)`` planned velocities there [rad/s].
    feedforward: ``(T, n)`` the plan's torques ``u*_t`` [N m].
    inertia: ``(T, n, n)`` the gain schedule ``M(x*_{t-1})`` [kg m^2].
    gains: :class:`PIDGains`.
    tau: control period [s].
    name: label in results.
    """

    def __init__(self, reference: np.ndarray, reference_velocity: np.ndarray,
                 feedforward: np.ndarray, inertia: np.ndarray, gains: PIDGains,
                 tau: float, *,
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
        self.inertia = np.asarray(inertia, dtype=float)
        if self.inertia.shape != (T1 - 1, n, n):
            raise ProblemDefinitionError(
                f"the inertia schedule has shape {self.inertia.shape}, need (T, n, n) = "
                f"({T1 - 1}, {n}, {n}).", term="pid", hint="use arm.mass_matrix(reference[:-1]).")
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
        ``arm`` supplies the inverse dynamics (through :mod:`acmpc_lib.arm.transcription`) and
        the mass matrices of the gain schedule; ``gains`` default: :class:`PIDGains` ().
        """
        from acmpc_lib.arm.transcription import trajectory_torques

        ext = np.vstack([np.asarray(prefix, float), np.asarray(plan_x, float)])
        reference = ext[1:]  # x*_{t-1}, t = 0 .. T
        # central differences: the plan's velocity at x*_{t-1}; the last instant (only a
        # reference for plots) falls back to the backward difference
        velocity = np.empty_like(reference)
        velocity[:-1] = (ext[2:] - ext[:-2]) / (2 * tau)
        velocity[-1] = (ext[-1] - ext[-2]) / tau
        ff = trajectory_torques(arm, prefix, plan_x, tau)
        inertia = arm.mass_matrix(reference[:-1])
        return cls(reference, velocity, ff, inertia, PIDGains() if gains is None else gains,
                   tau, name=name)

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
        kp, kd, ki = self.gains.matrices(self.inertia[t])
        u = self.feedforward[t] + kp @ e + kd @ de + ki @ self._integral
        self._stats = StepStats(status="pid", solve_time_s=time.perf_counter() - start)
        return u
