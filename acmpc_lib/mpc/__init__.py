"""The approximate constrained MPC step (thesis 4.1, Algorithm 4.1): one QP per step.

    from acmpc_lib.mpc import ACMPC, MPCConfig
    ctrl = ACMPC(plan, cost_to_go, MPCConfig(H=10, rho=1.0))
    step = ctrl.make_step(t, prefix)     # step.x is x_t, step.prediction x_{t:t+H-1}

Modules: :mod:`~acmpc_lib.mpc.cost_to_go` (the quadratic cost-to-go, recursion (4.4)),
:mod:`~acmpc_lib.mpc.config` (MPCConfig), :mod:`~acmpc_lib.mpc.step_qp` (the QP's
structure and numbers, StepQP), :mod:`~acmpc_lib.mpc.backends` (one solver workspace per
controller and step: cvxpy / Clarabel / DAQP / qpsolvers), :mod:`~acmpc_lib.mpc.controller`
(ACMPC, StepResult, MPCStats).
"""

from acmpc_lib.mpc.config import BACKENDS, LINEARIZATIONS, MPCConfig
from acmpc_lib.mpc.controller import (
    ACMPC,
    CompiledSteps,
    MPCStats,
    SharedTail,
    StepResult,
    problem_signature,
)
from acmpc_lib.mpc.cost_to_go import CostToGo, build_cost_to_go
from acmpc_lib.mpc.step_qp import StepQP, StepStructure

__all__ = [
    "ACMPC", "BACKENDS", "CompiledSteps", "CostToGo", "LINEARIZATIONS", "MPCConfig",
    "MPCStats", "StepQP", "SharedTail", "StepResult", "build_cost_to_go",
    "StepStructure", "problem_signature",
]
