"""The controller interface every closed-loop controller implements.

The runner (:func:`acmpc_lib.studies.scenarios.run_closed_loop`) knows controllers only through
:class:`Controller`: ``setup()`` once (build QPs, precompute gains), ``reset()`` before a
run, then one ``make_step(t, q, dq)`` per control period. Control step ``t`` (``0 .. T-1``)
is called at time ``t * tau`` with the measured joint positions ``q`` [rad] and velocities
``dq`` [rad/s]; the returned torque ``u`` [N m], shape ``(n,)``, is held (zero-order hold)
over ``[t tau, (t+1) tau]``, the period in which the plan reaches ``x*_t``.

After each step ``stats`` describes it (:class:`StepStats`: solver status, wall time,
whether a fallback was used, and the next position the controller aimed for, if any).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class StepStats:
    """What one control step reports.

    Attributes
    ----------
    status: solver status (``"optimal"``, ``"fallback"``, ``"pid"`` ...).
    solve_time_s: wall time of the step's computation [s].
    fallback: ``True`` when the controller could not use its own solution this step
        (e.g. the QP failed and the plan's or cost-to-go policy's step was used instead).
    x_next: ``(n,)`` the position the controller wants at ``(t+1) tau`` [rad], or ``None``.
    """

    status: str = "ok"
    solve_time_s: float = 0.0
    fallback: bool = False
    x_next: np.ndarray | None = None


@runtime_checkable
class Controller(Protocol):
    """A joint-torque feedback controller for one planned task (see module docstring).

    Attributes
    ----------
    name: a label used in results, tables and plots.
    stats: :class:`StepStats` of the last ``make_step``.
    """

    name: str

    @property
    def stats(self) -> StepStats: ...

    def setup(self) -> None:
        """One-time preparation (may be expensive, not timed by the runner)."""

    def reset(self) -> None:
        """Forget the state of a previous run (integrators, warm starts)."""

    def make_step(self, t: int, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Torque ``(n,)`` [N m] for control step ``t`` from the measured ``q``, ``dq``."""
        ...
