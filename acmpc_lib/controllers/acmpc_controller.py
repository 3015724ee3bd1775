"""The robot-aware adapter around :class:`acmpc_lib.mpc.ACMPC`.

``ACMPC`` works in positions only: given the prefix ``x_{t-2}, x_{t-1}`` it returns the next
position ``x_t``. The adapter turns the measured state into that prefix and the answer into
a joint torque, both through :mod:`acmpc_lib.arm.transcription` (3.1.1):

    prefix = prefix_from_state(q, dq, tau)                 # x_{t-1} = q, x_{t-2} = q - tau dq
    x_t    = acmpc.make_step(t, prefix).x
    u      = torque_for_next_position(arm, q, dq, x_t, tau)

The horizon ``H`` names the classic special cases: ``H = 1`` is the approximate constrained
LQR (ACLQR), ``H >= T`` is full replanning (the QP then always covers the remaining task).
"""

from __future__ import annotations

import time

import numpy as np

from acmpc_lib.controllers.base import StepStats


class ACMPCController:
    """:class:`~acmpc_lib.controllers.base.Controller` running one ACMPC QP per step.

    Parameters
    ----------
    mpc: an :class:`acmpc_lib.mpc.ACMPC` (its ``setup()`` is called by :meth:`setup`).
    arm: the :class:`~acmpc_lib.arm.robot.TwoLinkArm` model used for the inverse dynamics.
    tau: control period [s].
    name: label in results (e.g. ``"acmpc_h10"``).
    """

    def __init__(self, mpc, arm, tau: float, *, name: str = "acmpc") -> None:
        self.mpc = mpc
        self.arm = arm
        self.tau = float(tau)
        self.name = name
        self._stats = StepStats(status="not run")
        self._ready = False

    @property
    def stats(self) -> StepStats:
        return self._stats

    def setup(self) -> None:
        """Build the MPC's parametrised QPs (once)."""
        if not self._ready:
            self.mpc.setup()
            self._ready = True

    def reset(self) -> None:
        """Forget warm starts of a previous run."""
        self.setup()
        self.mpc.reset()
        self._stats = StepStats(status="not run")

    def make_step(self, t: int, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Torque ``(n,)`` [N m] that drives the measured state towards the MPC's ``x_t``."""
        from acmpc_lib.arm.transcription import prefix_from_state, torque_for_next_position

        start = time.perf_counter()
        q = np.asarray(q, float)
        dq = np.asarray(dq, float)
        step = self.mpc.make_step(t, prefix_from_state(q, dq, self.tau))
        x_t = np.asarray(step.x, float)
        u = np.asarray(torque_for_next_position(self.arm, q, dq, x_t, self.tau), float)
        self._stats = StepStats(status=str(step.status),
                                solve_time_s=time.perf_counter() - start,
                                fallback=bool(step.used_fallback), x_next=x_t)
        return u
