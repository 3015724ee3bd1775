"""The robot-aware adapter around :class:`acmpc_lib.mpc.ACMPC`.

``ACMPC`` works in positions only: given the prefix ``x_{t-2}, x_{t-1}`` it returns the next
position ``x_t``. The adapter turns the measurement into that prefix and the answer into a
joint torque, both through one object, the seam
:class:`acmpc_lib.arm.seam.ZeroOrderHoldSeam` (the controller's discrete picture of the
simulator's zero-order hold)::

    prefix = seam.prefix(t, q, dq)          # measured positions at steps t-1 and t
    step   = acmpc.make_step(t, prefix)     # x_t and the prediction x_{t:t+H-1}
    v_t    = seam.reference_velocity(q, step.x, x_{t+1})   # central difference
    u      = seam.torque(q, dq, step.x, v_next=v_t)

With the ``"exact"`` seam and neither noise nor disturbance the closed loop is the plan (the
plan is a fixed point of the ACMPC step, and the seam realises it exactly at every control
instant), at the price of alternating torques. The default ``"smooth"`` seam trades a small
distance to the samples for torques as smooth as the plan's (chapter 4).

The horizon ``H`` names the classic special cases: ``H = 1`` is the approximate constrained
LQR (ACLQR), ``H >= T`` is full replanning (the QP then always covers the remaining task).
"""

from __future__ import annotations

import time

import numpy as np

from acmpc_lib.arm.seam import ZeroOrderHoldSeam
from acmpc_lib.controllers.base import StepStats


class ACMPCController:
    """:class:`~acmpc_lib.controllers.base.Controller` running one ACMPC QP per step.

    Parameters
    ----------
    mpc: an :class:`acmpc_lib.mpc.ACMPC` (its ``setup()`` is called by :meth:`setup`).
    arm: the :class:`~acmpc_lib.arm.robot.TwoLinkArm` model of the controller.
    tau: control period [s].
    name: label in results (e.g. ``"acmpc_h10"``).
    seam: the :class:`~acmpc_lib.arm.seam.ZeroOrderHoldSeam` (default: ``arm``, ``tau``,
        no table; pass the controller's nominal table for exact contact steps).
    """

    def __init__(self, mpc, arm, tau: float, *, name: str = "acmpc",
                 seam: ZeroOrderHoldSeam | None = None) -> None:
        self.mpc = mpc
        self.arm = arm
        self.tau = float(tau)
        self.name = name
        self.seam = ZeroOrderHoldSeam(arm, None, tau=self.tau) if seam is None else seam
        self._stats = StepStats(status="not run")
        self._ready = False

    @property
    def stats(self) -> StepStats:
        return self._stats

    def setup(self) -> None:
        """Build the MPC's parametrised QPs and the seam's workspace (once)."""
        if not self._ready:
            self.mpc.setup()
            self.seam.setup()
            self._ready = True

    def reset(self) -> None:
        """Forget warm starts and the previous measured position of a previous run."""
        self.setup()
        self.mpc.reset()
        self.seam.reset()
        self._stats = StepStats(status="not run")

    def position_after(self, t: int, step) -> np.ndarray:
        """``x_{t+1}`` ``(n,)`` [rad] for the seam's velocity: the MPC's own prediction when
        its horizon holds two positions; for ``H = 1`` the answer moved by the plan's
        increment ``x*_{t+1} - x*_t``; at the last step ``x_t`` (the task ends at rest)."""
        pred = np.asarray(step.prediction, float)
        if len(pred) >= 2:
            return pred[1]
        plan_x = np.asarray(self.mpc.plan.x, float)
        if t + 1 < len(plan_x):
            return pred[0] + plan_x[t + 1] - plan_x[t]
        return pred[0]

    def make_step(self, t: int, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Torque ``(n,)`` [N m] whose zero-order hold samples the MPC's ``x_t`` next."""
        start = time.perf_counter()
        q = np.asarray(q, float)
        dq = np.asarray(dq, float)
        step = self.mpc.make_step(t, self.seam.prefix(t, q, dq))
        x_t = np.asarray(step.x, float)
        v_t = self.seam.reference_velocity(q, x_t, self.position_after(t, step))
        u = np.asarray(self.seam.torque(q, dq, x_t, v_next=v_t), float)
        self._stats = StepStats(status=str(step.status),
                                solve_time_s=time.perf_counter() - start,
                                fallback=bool(step.used_fallback), x_next=x_t)
        return u
