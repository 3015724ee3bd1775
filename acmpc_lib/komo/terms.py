"""Cost and constraint terms of a KOMO problem, and small factory functions for them.

A term is a feature, the set of time steps where it applies, a weight and a target:

* ``cost``: adds ``weight * ||phi(x_{t-k:t}) - target||^2`` for every ``t`` in ``times``;
  its sum-of-squares residual is ``sqrt(weight) * (phi - target)``.
* ``inequality``: ``scale * (phi(x_{t-k:t}) - target) <= 0`` for every ``t``.
* ``equality``: ``scale * (phi(x_{t-k:t}) - target) = 0`` for every ``t``.

``target`` is either one vector ``(d,)`` for all times or one row per time ``(len(times), d)``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.komo.features import Feature


class TermKind(StrEnum):
    """What a term contributes: a cost, an inequality ``<= 0`` or an equality ``= 0``."""

    COST = "cost"
    INEQ = "ineq"
    EQ = "eq"


@dataclass(frozen=True)
class Term:
    """One term of a KOMO problem (see the module docstring for its meaning).

    Attributes
    ----------
    name: unique name, used in messages and to look up multipliers.
    feature: the :class:`~acmpc_lib.komo.features.Feature` evaluated on ``x_{t-k:t}``.
    kind: :class:`TermKind`.
    times: int array of time steps ``t`` in ``[0, T-1]``.
    weight: cost weight (``>= 0``) or constraint scale (``> 0``).
    target: ``(d,)`` or ``(len(times), d)``; zeros when ``None``.
    """

    name: str
    feature: Feature
    kind: TermKind
    times: np.ndarray
    weight: float = 1.0
    target: np.ndarray | None = field(default=None)

    def targets(self) -> np.ndarray:
        """The target as an array ``(len(times), d)``."""
        d, m = self.feature.dim, len(self.times)
        if self.target is None:
            return np.zeros((m, d))
        tgt = np.asarray(self.target, dtype=float)
        return np.broadcast_to(tgt.reshape(-1, d) if tgt.ndim == 2 else tgt, (m, d))

    def validate(self, T: int, n: int, k: int) -> None:
        """Raise :class:`ProblemDefinitionError` naming this term if anything is off."""
        name, f = self.name, self.feature
        if f.n != n:
            raise ProblemDefinitionError(
                f"its feature '{f.name}' works on configurations of size {f.n}, the problem's"
                f" are of size n={n}.", term=name, hint="build the feature with the problem's n.")
        if f.order > k:
            raise ProblemDefinitionError(
                f"its feature '{f.name}' has order {f.order} but the problem's order is k={k}.",
                term=name,
                hint=f"give the problem a prefix with {f.order} rows (k={f.order}).")
        times = np.asarray(self.times)
        if times.size == 0:
            raise ProblemDefinitionError("its set of time steps is empty.", term=name,
                                         hint="list at least one time step in [0, T-1].")
        if times.ndim != 1 or not np.issubdtype(times.dtype, np.integer):
            raise ProblemDefinitionError("times must be a 1-D list of integers.", term=name)
        bad = times[(times < 0) | (times >= T)]
        if bad.size:
            raise ProblemDefinitionError(
                f"time step {int(bad[0])} is outside [0, T-1] = [0, {T - 1}].",
                term=name, time_step=int(bad[0]), hint="use time steps between 0 and T-1.")
        if len(np.unique(times)) != len(times):
            raise ProblemDefinitionError("a time step is listed twice.", term=name)
        w = self.weight
        if not np.isfinite(w):
            raise ProblemDefinitionError(f"its weight is {w}.", term=name,
                                         hint="use a finite, non-negative number.")
        if self.kind is TermKind.COST and w < 0:
            raise ProblemDefinitionError(
                f"its weight is negative ({w}); a negative weight makes the cost non-convex and "
                "rewards the very thing the term penalises.", term=name,
                hint="use a weight >= 0 (0 switches the term off).")
        if self.kind is not TermKind.COST and w <= 0:
            raise ProblemDefinitionError(
                f"a constraint scale must be positive, got {w}.", term=name,
                hint="use a positive scale (1 is fine); flip the feature's sign instead.")
        if self.target is not None:
            tgt = np.asarray(self.target, dtype=float)
            if tgt.shape not in ((f.dim,), (len(times), f.dim)):
                raise ProblemDefinitionError(
                    f"its target has shape {tgt.shape}, expected ({f.dim},) or "
                    f"({len(times)}, {f.dim}).", term=name,
                    hint="give one target vector, or one row per time step.")
            bad_rows = np.nonzero(~np.isfinite(tgt.reshape(-1, f.dim)).all(axis=1))[0]
            if bad_rows.size:
                t_bad = int(times[bad_rows[0]]) if tgt.ndim == 2 else None
                raise ProblemDefinitionError("its target contains NaN or inf.", term=name,
                                             time_step=t_bad, hint="use finite target values.")


def _times(times: Iterable[int] | int) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(times))
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)):
            arr = arr.astype(int)
    return arr if arr.size else np.zeros(0, dtype=int)


def cost(name: str, feature: Feature, times: Iterable[int] | int, weight: float = 1.0,
         target: np.ndarray | None = None) -> Term:
    """A sum-of-squares cost ``weight * ||phi - target||^2`` at each of ``times``."""
    return Term(name, feature, TermKind.COST, _times(times), float(weight), target)


def inequality(name: str, feature: Feature, times: Iterable[int] | int, scale: float = 1.0,
               target: np.ndarray | None = None) -> Term:
    """An inequality ``scale * (phi - target) <= 0`` at each of ``times``."""
    return Term(name, feature, TermKind.INEQ, _times(times), float(scale), target)


def equality(name: str, feature: Feature, times: Iterable[int] | int, scale: float = 1.0,
             target: np.ndarray | None = None) -> Term:
    """An equality ``scale * (phi - target) = 0`` at each of ``times``."""
    return Term(name, feature, TermKind.EQ, _times(times), float(scale), target)
