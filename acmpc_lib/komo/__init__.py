"""k-order motion optimisation: features, terms, the banded problem (thesis 3.1)."""

from acmpc_lib.komo.features import (
    AffineFeature,
    Difference,
    Feature,
    PointFeature,
    acceleration,
    jerk,
    position,
    velocity,
)
from acmpc_lib.komo.problem import (
    BandedEvaluation,
    Evaluation,
    KOMOProblem,
    RowBlock,
    StageEvaluation,
)
from acmpc_lib.komo.terms import Term, TermKind, cost, equality, inequality

__all__ = [
    "AffineFeature", "BandedEvaluation", "Difference", "Evaluation", "Feature", "KOMOProblem",
    "PointFeature", "RowBlock", "StageEvaluation", "Term", "TermKind", "acceleration", "cost",
    "equality", "inequality", "jerk", "position", "velocity",
]
