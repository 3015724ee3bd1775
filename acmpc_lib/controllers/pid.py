"""PID baselines of thesis 5.2.4 around the plan: a plain joint PID and a computed-torque one.

Both stabilise the error between the plan and the measured state on top of the plan's own
feed-forward torque ("a PID stabilizing the error between the planned trajectory and the
current state", thesis 5.2.4):

    u_t = u*_t + K_p(t) e_t + K_d(t) de_t + K_i(t) sum_{s<=t} e_s tau,
    e_t = x*_{t-1} - q(t tau),   de_t = v*_t - dq(t tau),

where ``x*_{t-1}`` is where the plan is at time ``t tau`` (``x*_{-1}`` is the plan's prefix).
The reference ``x*``, its velocity ``v*_t`` and the feed-forward ``u*_t`` are an
*executable reference*: a torque sequence and the states the noise-free nominal simulator
reaches under it, so that without noise and disturbance ``e = de = 0`` and either PID
follows it exactly; every deviation is pulled back to it whatever the task would prefer.
:meth:`PIDController.from_plan` takes it from the seam
(:meth:`acmpc_lib.arm.seam.ZeroOrderHoldSeam.trajectory`: the plan itself with the exact
seam; a smooth, slightly lagging copy with the smooth seam), :meth:`PIDController.from_reference`
from any noise-free run (the scenarios use the plan's own LQR, ``aclqr``, which corrects the
smooth seam's lag at the start: ``acmpc_lib.studies.scenarios.executable_reference``).

The gains are error dynamics ``e'' + 2 zeta omega e' + omega^2 e = 0`` through an inertia
matrix ``M_t`` (:meth:`PIDGains.matrices`: ``K_p = omega^2 M_t``, ``K_d = 2 zeta omega M_t``,
``K_i = omega^2 M_t / T_i``). The two variants differ only in ``M_t``:

* ``schedule="diagonal"`` -- **the plain joint PID** (controller ``"pid"``): constant
  *diagonal* gains, each joint tuned for the inertia it shows when the other joint swings
  freely, ``1 / (M^{-1})_ii`` at the start pose ``x*_{-1}`` (1.7 and 0.31 kg m^2). The
  coupling is left to the feedback. Tuning with ``M_ii`` instead (12.5 and 2.3 kg m^2) is
  unstable at the default ``omega``: ``M^{-1} diag(M_ii)`` has an eigenvalue of 14 at the
  stretched start, so one error mode rings at ``omega sqrt(14)``, and ``117 rad/s x 10 ms``
  is beyond what the zero-order hold tolerates. With ``1/(M^{-1})_ii`` the eigenvalues are
  1.93 and 0.07 (one mode stiffer, one much softer than ``omega``).
* ``schedule="computed_torque"`` -- **a computed-torque tracker** (controller ``"pid_ct"``):
  ``M_t = M(x*_{t-1})``, the full mass matrix along the plan, so that to first order every
  joint-space error obeys the same decoupled dynamics. This is not a plain PID: it uses the
  arm's model in the feedback as well as in the feed-forward (``K_p`` is about
  ``[[12339, 4872], [4872, 2232]] N m/rad`` at the start for the default ``omega``).

The default ``omega = 2 pi 5 Hz = 31.4 rad/s``, ``zeta = 1`` and ``T_i = 1 s`` bring an error
back within about ``4.7 / omega = 0.15 s``, several times faster than the 0.5 s task: a
*stiff* spring towards the planned positions. ``omega tau = 0.31`` keeps the 10 ms zero-order
hold inside its stability margin.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from acmpc_lib.controllers.base import StepStats
from acmpc_lib.errors import ProblemDefinitionError, require_real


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
        for name in ("omega", "zeta", "integral_time"):
            require_real(getattr(self, name), name, term="pid",
                         hint="e.g. omega=31.4 rad/s, zeta=1, integral_time=1 s.")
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
    """Joint-space PID around the plan with the plan's feed-forward torque (module docstring).

    Parameters
    ----------
    reference: ``(T + 1, n)`` planned positions at the control instants ``t tau``,
        ``t = 0 .. T`` (row ``t`` is ``x*_{t-1}``) [rad].
    reference_velocity: ``(T + 1, n)`` planned velocities there [rad/s].
    feedforward: ``(T, n)`` the plan's torques ``u*_t`` [N m].
    inertia: ``(T, n, n)`` the gain schedule ``M_t`` [kg m^2] (constant diagonal for the
        plain PID, ``M(x*_{t-1})`` for the computed-torque tracker).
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
                  gains: PIDGains | None = None, *, name: str = "pid",
                  schedule: str = "diagonal", seam=None) -> PIDController:
        """Reference, velocity, feed-forward and gain schedule from a planned trajectory.

        ``plan_x``: ``(T, n)`` plan ``x*_{0:T-1}``; ``prefix``: ``(2, n)`` ``x*_{-2}, x*_{-1}``
        (the arm starts there at rest). ``seam``: the
        :class:`~acmpc_lib.arm.seam.ZeroOrderHoldSeam` that realises the plan (default: the
        arm without table; pass the nominal table for exact contact steps). ``schedule``:
        ``"diagonal"`` (plain PID) or ``"computed_torque"`` (module docstring). ``gains``
        default: :class:`PIDGains` ().
        """
        from acmpc_lib.arm.seam import ZeroOrderHoldSeam

        prefix = np.asarray(prefix, float)
        plan_x = np.asarray(plan_x, float)
        if seam is None:
            seam = ZeroOrderHoldSeam(arm, None, tau=tau)
        seam.setup()
        # the executable reference: what the noise-free nominal arm does under the seam's
        # open-loop torques (the plan itself with the exact seam, to its tolerance)
        ff, reference, velocity = seam.trajectory(prefix[-1], np.zeros(prefix.shape[1]),
                                                  plan_x)
        return cls.from_reference(arm, ff, reference, velocity, tau, gains, name=name,
                                  schedule=schedule)

    @classmethod
    def from_reference(cls, arm, u: np.ndarray, q: np.ndarray, dq: np.ndarray, tau: float,
                       gains: PIDGains | None = None, *, name: str = "pid",
                       schedule: str = "diagonal") -> PIDController:
        """PID around an executable reference: torques ``u`` ``(T, n)`` [N m] and the
        positions ``q`` and velocities ``dq`` ``(T + 1, n)`` [rad, rad/s] the noise-free
        nominal arm reaches with them at the instants ``0 .. T tau`` (for example a
        noise-free closed-loop run's ``u``, ``q``, ``dq``). ``schedule``: as in
        :meth:`from_plan`; the plain PID's gains are tuned at ``q[0]``."""
        if schedule not in ("diagonal", "computed_torque"):
            raise ProblemDefinitionError(
                f"unknown gain schedule {schedule!r}.", term="pid",
                hint="use 'diagonal' (plain PID) or 'computed_torque'.")
        u, q, dq = (np.asarray(a, float) for a in (u, q, dq))
        if schedule == "computed_torque":
            inertia = arm.mass_matrix(q[:-1])
        else:
            m0 = np.diag(1.0 / np.diag(np.linalg.inv(arm.mass_matrix(q[0]))))
            inertia = np.repeat(m0[None], len(u), axis=0)
        return cls(q, dq, u, inertia, PIDGains() if gains is None else gains, tau, name=name)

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
