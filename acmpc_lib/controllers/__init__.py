"""Closed-loop controllers behind one small interface (:class:`Controller`).

* :class:`PIDController` - the PID baselines of thesis 5.2.4: the plain joint PID
  (``schedule="diagonal"``) and the computed-torque tracker (``"computed_torque"``).
* :class:`ACMPCController` - the robot-aware adapter around :class:`acmpc_lib.mpc.ACMPC`
  (imported lazily from :mod:`acmpc_lib.controllers.acmpc_controller`).
"""

from acmpc_lib.controllers.base import Controller, StepStats
from acmpc_lib.controllers.pid import PIDController, PIDGains

__all__ = ["Controller", "PIDController", "PIDGains", "StepStats"]
