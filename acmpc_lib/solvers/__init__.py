"""Offline optimal control solvers returning a :class:`Plan` with multipliers (thesis 4.2)."""

from acmpc_lib.solvers.plan import KKTResiduals, Plan, kkt_residuals

__all__ = ["KKTResiduals", "Plan", "kkt_residuals"]
