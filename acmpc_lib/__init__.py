"""acmpc_lib: approximate constrained model predictive control, for teaching.

Data flows one way::

    KOMOProblem -> solve (Plan with multipliers) -> CostToGo -> controller
                -> Simulator loop -> metrics -> plots

Each arrow is a small dataclass. See the README for the chapter map.
"""

from acmpc_lib.errors import (
    ACMPCError,
    InfeasibleProblemError,
    NonConvexTermError,
    NotPositiveDefiniteError,
    ProblemDefinitionError,
    SolverError,
)

__version__ = "0.1.0"

__all__ = [
    "ACMPCError",
    "InfeasibleProblemError",
    "NonConvexTermError",
    "NotPositiveDefiniteError",
    "ProblemDefinitionError",
    "SolverError",
    "__version__",
]
