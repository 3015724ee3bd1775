"""The 1D trajectory optimisation example of thesis 5.1, (5.1).

A single coordinate moves from rest at ``start`` to rest at ``target`` in ``T`` steps while
the sum of squared k-th differences is minimised::

    min  sum_{t=0}^{T-1} || D^k x_t ||^2
    s.t. x_{T-1} - target = 0,  x_{T-1} - x_{T-2} = 0,

with the prefix ``x_{-k} = ... = x_{-1} = start`` encoding the initial position and zero
initial velocity. ``k = 2`` is the thesis's acceleration penalty; ``k = 1`` (velocity) and
``k = 3`` (jerk) are the variants a student can swap in.
"""

from __future__ import annotations

import numpy as np

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.komo import Difference, KOMOProblem, cost, equality, position, velocity

_PENALTY_NAME = {1: "velocity", 2: "acceleration", 3: "jerk"}


def oned_problem(T: int = 50, k: int = 2, target: float = 1.0, start: float = 0.0) -> KOMOProblem:
    """The 1D example (5.1) as a :class:`KOMOProblem` with ``n = 1``.

    Parameters
    ----------
    T: number of time steps ``x_0 .. x_{T-1}`` (>= 1; the final-velocity equality couples
        ``x_{T-2}`` and ``x_{T-1}``, so ``T = 1`` contradicts a rest start unless
        ``start == target``).
    k: order of the difference penalty: 1 velocity, 2 acceleration (thesis), 3 jerk.
    target: final position ``x*_{T-1}`` [unitless].
    start: initial position ``x*_{-1}``; the prefix repeats it ``k`` times.

    Terms: cost ``"acceleration"`` (or ``"velocity"`` / ``"jerk"``, named after the order) at
    every step, equalities ``"final_position"`` and ``"final_velocity"`` at ``T-1``.
    """
    if not isinstance(k, int | np.integer) or not 1 <= k <= 3:
        raise ProblemDefinitionError(f"k must be 1, 2 or 3, got {k!r}.", term="oned",
                                     hint="1 = velocity, 2 = acceleration, 3 = jerk penalty.")
    if not isinstance(T, int | np.integer) or T < 1:
        raise ProblemDefinitionError(f"T must be a positive integer, got {T!r}.", term="oned",
                                     hint="use e.g. T = 50 time steps.")
    for label, value in (("target", target), ("start", start)):
        if not np.isfinite(value):
            raise ProblemDefinitionError(f"{label} is {value}.", term="oned",
                                         hint="use a finite number.")
    k, T = int(k), int(T)
    prefix = np.full((k, 1), float(start))
    terms = [
        cost(_PENALTY_NAME[k], Difference(k, 1), range(T)),
        equality("final_position", position(1), T - 1, target=np.array([float(target)])),
        equality("final_velocity", velocity(1), T - 1),
    ]
    return KOMOProblem(T, prefix, terms, name=f"oned_k{k}")
