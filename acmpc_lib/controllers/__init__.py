"""Closed-loop controllers behind one small interface (:class:`Controller`).

* :class:`PIDController` - the joint-space PID baseline (thesis 5.2.4).
* :class:`ACMPCController` - the robot-aware adapter around :class:`acmpc_lib.mpc.ACMPC`
  (imported lazily from :mod:`acmpc_lib.controllers.acmpc_controller`).
"""

from acmpc_lib.controllers.base import Controller, StepStats
from acmpc_lib.controllers.pid import PIDController, PIDGains

__all__ = ["Controller", "PIDController", "PIDGains", "StepStats"]
