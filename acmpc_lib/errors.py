"""The library's own exceptions.

Every error a student can trigger (a bad shape, a NaN, a negative weight, an infeasible
edit, a non-convex term, a solver failure) is raised as a subclass of :class:`ACMPCError`
with a message that names the term, the time step and what to change. The CLI catches
:class:`ACMPCError`, prints one line and exits non-zero.
"""

from __future__ import annotations


class ACMPCError(Exception):
    """Base class of every error raised on purpose by :mod:`acmpc_lib`.

    Parameters
    ----------
    message:
        What went wrong, in words.
    term:
        Name of the cost/constraint term involved, if any.
    time_step:
        Time step ``t`` involved, if any.
    hint:
        What the user should change.
    """

    def __init__(
        self,
        message: str,
        *,
        term: str | None = None,
        time_step: int | None = None,
        hint: str | None = None,
    ) -> None:
        self.term = term
        self.time_step = time_step
        self.hint = hint
        self.bare_message = message
        parts = []
        if term is not None:
            parts.append(f"term '{term}'")
        if time_step is not None:
            parts.append(f"time step t={time_step}")
        where = (" at ".join(parts) + ": ") if parts else ""
        text = where + message
        if hint:
            text += f" Hint: {hint}"
        super().__init__(text)


class ProblemDefinitionError(ACMPCError, ValueError):
    """A problem, term or model was defined with bad data (shape, NaN, sign, range)."""


class InfeasibleProblemError(ACMPCError):
    """The constraints cannot be satisfied together."""


class SolverError(ACMPCError):
    """A numerical solver failed or did not converge."""


class NotPositiveDefiniteError(ACMPCError):
    """A matrix that must be positive definite (e.g. ``E_t`` of the recursion) is not."""


class NonConvexTermError(ACMPCError):
    """A user-written cvxpy term breaks the disciplined convex (DCP/DPP) rules."""


class CompiledStoreWarning(UserWarning):
    """A file of compiled step problems (:class:`acmpc_lib.mpc.store.CompiledStore`) could not
    be used; the step was compiled again and the file replaced."""


class FallbackWarning(UserWarning):
    """A solver step did not give a usable answer and a documented fallback answered.

    Raised (as a warning, once per controller and fallback kind) next to the counter
    ``stats.fallback_count`` that records every fallback.

    Attributes
    ----------
    kind: which fallback answered (e.g. ``"policy"``, ``"plan"``, ``"sqp"``).
    time_step: the first time step ``t`` where it happened.
    status: the solver status (or the exception / rejection reason).
    """

    def __init__(self, message: str, *, kind: str | None = None,
                 time_step: int | None = None, status: str | None = None) -> None:
        super().__init__(message)
        self.kind, self.time_step, self.status = kind, time_step, status


class ExtraCostFallbackWarning(FallbackWarning):
    """A fallback answered a step that carries the user's ``extra_cost`` (a cvxpy term of
    :class:`~acmpc_lib.mpc.MPCConfig`): the term is the first suspect (its weights or scale),
    so the warning says so."""


class SimulationDivergedError(SolverError):
    """The arm simulation left its physical bounds or became non-finite (raised by
    :class:`acmpc_lib.arm.simulator.Simulator` inside the RK4 substeps, naming ``t``, the
    state and the likely cause: torque size, contact or step size)."""


def require_real(value: object, name: str, *, term: str, hint: str = "",
                 integer: bool = False) -> None:
    """Raise :class:`ProblemDefinitionError` naming ``name`` unless ``value`` is a real
    number (a whole number with ``integer=True``); booleans and strings are not numbers.

    The range checks stay with each constructor; this only keeps a wrong type from
    surfacing as a bare ``TypeError`` of an operator deep inside."""
    import numbers

    ok = isinstance(value, numbers.Integral if integer else numbers.Real) \
        and not isinstance(value, bool)
    if not ok:
        kind = "a whole number" if integer else "a number"
        raise ProblemDefinitionError(f"{name} must be {kind}, got {value!r}.", term=term,
                                     hint=hint or f"pass {name} as {kind}.")

