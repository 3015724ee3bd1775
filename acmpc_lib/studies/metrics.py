"""Closed-loop metrics (thesis 5.2.4): task cost, compliance, contact behaviour.

All functions work on plain arrays so that they can be tested on synthetic trajectories.
Time convention (CONTRIBUTING): control instant ``i`` is at ``i tau``, ``i = 0 .. T``; the
plan is at ``x*_{i-1}`` there (``x*_{-1}`` = last prefix row).

Definitions
-----------
* **cost**: the task's own cost (5.5) ``sum_s ||x_{s-2} - 2x_{s-1} + x_s||^2 + xi ||D_c||^2``
  evaluated on the *measured* positions at the control instants, ``x_s = q((s+1) tau)``,
  with the measured prefix ``x_{-1} = q(0)``, ``x_{-2} = q(0) - tau dq(0)``. Only the cost
  terms count; constraints are reported separately by the problem.
* **t_b** (settling time): the error ``e_i`` between measured output and plan at control
  instant ``i`` is the Euclidean norm in joint space [rad] or in end-effector space [m].
  Given a tolerance ``delta`` and the disturbance start ``t_0``, ``t_b = t_s - t_0`` where
  ``t_s`` is the instant the error crosses into the band for good: between the last
  control instant ``>= t_0`` with ``e_i > delta`` and the next one (from which on
  ``e_i <= delta`` up to the end), located by linear interpolation of ``e`` between the two.
  The resolution is thus far below the 10 ms period (for an error that changes smoothly
  between the instants), so a spread of ``t_b`` or ``eta_c`` over seeds means something.
  ``t_b = inf`` when the last error exceeds ``delta`` (never back); ``t_b = 0`` when the
  output never leaves the band after ``t_0``.
* **eta_c** = ``1 / t_b`` [1/s] (``inf`` for ``t_b = 0``, ``0`` for ``t_b = inf``). The
  larger ``t_b``, the longer the controller lets the system stay away from the plan: the
  more compliant it is, and the *smaller* ``eta_c``.
* **first contact time**: the first simulation instant at which the end-effector
  penetrates the table (gap ``D_c < 0``) [s]; ``nan`` when it never does.
* **undefined values in JSON** (:func:`explain_undefined`): ``t_b = inf`` (never settles)
  makes ``t_b`` *and* ``eta_c`` ``null`` with ``"t_b_reason"`` / ``"eta_c_reason"`` beside them;
  ``t_b = 0`` makes ``eta_c`` ``null`` (unbounded); no contact makes ``first_contact_time``
  ``null`` with ``"first_contact_time_reason"``. No other metric may be non-finite.
* **planned sliding phase**: control steps ``s`` from the first to the last step where the
  plan touches the table (:func:`acmpc_lib.tasks.sliding.contact_summary`); in time, the periods
  ``[s tau, (s+1) tau]``.
* **sliding fraction**: fraction of the planned sliding steps at whose end (the instant
  ``(s+1) tau`` where ``x_s`` is reached) the end-effector is in contact (gap < 0).
* **max plan error** (``max_plan_error_rad``): the largest joint error to the plan over the
  run, ``max_i max_j |q_j(i tau) - x*_{i-1, j}|`` over the control instants [rad] (0 when the
  closed loop reproduces its plan).
* **contact force mean / max**: over the simulation samples in the planned sliding phase at
  which the end-effector is in contact (mean *while in contact*, so short contacts give a
  large mean, as in the thesis's numbers) [N]; ``0`` when there is no contact.
* **contact force peak** (``contact_force_peak_n``): the largest normal force over the
  *whole run* on the 1 ms substeps [N], impacts before the planned sliding phase included.

Between the samples (what a control engineer reads off the torque and force plots,
:func:`torque_stats`, :func:`intersample_gap_max`):

* **torque max** (``torque_max_nm``): ``max_t max_j |u_{t,j}|`` over the commanded torques
  [N m].
* **torque increment RMS** (``torque_increment_rms_nm``): the root mean square over the
  joints and the steps ``t >= 2`` of ``u_t - u_{t-1}`` [N m]: the first period (the start
  from rest, ``t = 1``) is left out, it is bounded by the torque max instead.
* **intersample gap max** (``intersample_gap_max_mm``): the largest height of the
  end-effector above the table, ``max D_c``, over the 1 ms substeps of the planned sliding
  phase [mm] (negative: it never left the table): the bounce a sampled loop hides.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from acmpc_lib.errors import ProblemDefinitionError


@dataclass(frozen=True)
class Metrics:
    """The metrics of one closed-loop run (units: s, 1/s, N; see module docstring)."""

    cost: float
    eta_c: float
    t_b: float
    first_contact_time: float
    sliding_fraction: float
    contact_force_mean: float
    contact_force_max: float
    fallbacks: int
    max_step_time_s: float
    max_plan_error_rad: float = 0.0
    torque_max_nm: float = 0.0
    torque_increment_rms_nm: float = 0.0
    intersample_gap_max_mm: float = 0.0
    contact_force_peak_n: float = 0.0

    def as_dict(self) -> dict[str, float]:
        """Plain dict (the CLI's per-controller object)."""
        return {k: (int(v) if k == "fallbacks" else float(v)) for k, v in asdict(self).items()}


METRIC_NAMES: tuple[str, ...] = tuple(Metrics.__dataclass_fields__)

#: why a metric has no finite value (the JSON then holds ``null`` and ``<name>_reason``)
T_B_NEVER = "never within the band before the end"
ETA_C_NEVER = "t_b is undefined: never within the band before the end"
ETA_C_UNBOUNDED = "t_b = 0: never left the band after the disturbance, so 1/t_b is unbounded"
NO_CONTACT = "the end-effector never touched the table"
NO_SLIDING_PHASE = "the plan has no sliding phase"
#: the metrics that can be undefined (each has a ``<name>_reason`` key in the JSON)
UNDEFINABLE = ("t_b", "eta_c", "first_contact_time", "intersample_gap_max_mm")


def explain_undefined(values: dict[str, Any]) -> dict[str, Any]:
    """``values`` (:meth:`Metrics.as_dict`) with every undefined metric as ``None`` and a
    ``"<name>_reason"`` beside it (module docstring, "undefined values in JSON"; the reason
    key of each :data:`UNDEFINABLE` metric is always there, ``None`` when it is defined);
    finite values are kept, any other non-finite value is left for the caller to reject."""
    out = dict(values)
    reasons: dict[str, str | None] = {}
    t_b = values.get("t_b")
    if t_b is not None and t_b == math.inf:
        reasons["t_b"] = T_B_NEVER
        reasons["eta_c"] = ETA_C_NEVER
    elif t_b == 0 and values.get("eta_c") == math.inf:
        reasons["eta_c"] = ETA_C_UNBOUNDED
    fct = values.get("first_contact_time")
    if fct is not None and math.isnan(fct):
        reasons["first_contact_time"] = NO_CONTACT
    gap = values.get("intersample_gap_max_mm")
    if gap is not None and math.isnan(gap):
        reasons["intersample_gap_max_mm"] = NO_SLIDING_PHASE
    for name in UNDEFINABLE:  # the same keys every time; the reason is None when defined
        if name in values:
            out[f"{name}_reason"] = reasons.get(name)
    for name in reasons:
        out[name] = None
    return out


def max_plan_error(q_instants: np.ndarray, plan_instants: np.ndarray) -> float:
    """Largest joint error [rad] between measured and planned positions, ``(N, n)`` each."""
    q_instants = np.asarray(q_instants, float)
    plan_instants = np.asarray(plan_instants, float)
    if q_instants.shape != plan_instants.shape:
        raise ProblemDefinitionError(
            f"measured {q_instants.shape} and plan {plan_instants.shape} differ in shape.",
            term="max_plan_error", hint="pass both at the control instants (T+1, n).")
    return float(np.max(np.abs(q_instants - plan_instants)))


def tracking_error(output: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Euclidean error per instant, ``(N, d), (N, d) -> (N,)`` (units of the output)."""
    output = np.asarray(output, float)
    reference = np.asarray(reference, float)
    if output.shape != reference.shape:
        raise ProblemDefinitionError(
            f"output {output.shape} and reference {reference.shape} differ in shape.",
            term="tracking_error", hint="pass both at the same control instants.")
    return np.linalg.norm(output - reference, axis=-1)


def settling_time(times: np.ndarray, error: np.ndarray, tol: float, t_start: float) -> float:
    """``t_b`` [s]: how long after ``t_start`` the error enters ``[0, tol]`` for good
    (the crossing interpolated between two control instants, module docstring).

    ``times``, ``error``: ``(N,)`` increasing instants [s] and errors. See module docstring
    for the edge cases (``0`` never left, ``inf`` never back).
    """
    times = np.asarray(times, float)
    error = np.asarray(error, float)
    if times.shape != error.shape or times.ndim != 1:
        raise ProblemDefinitionError("times and error must be 1-D arrays of equal length.",
                                     term="settling_time")
    if not tol > 0:
        raise ProblemDefinitionError(f"the tolerance must be positive, got {tol}.",
                                     term="settling_time", hint="e.g. 0.05 rad or 0.02 m.")
    after = times >= t_start - 1e-12
    if not np.any(after):
        raise ProblemDefinitionError(f"no instant at or after t_start = {t_start} s.",
                                     term="settling_time")
    t_after, e_after = times[after], error[after]
    outside = np.nonzero(~(e_after <= tol))[0]  # NaN counts as outside
    if outside.size == 0:
        return 0.0
    last = int(outside[-1])
    if last == len(e_after) - 1:
        return float("inf")
    e_out, e_in = float(e_after[last]), float(e_after[last + 1])
    t_out, t_in = float(t_after[last]), float(t_after[last + 1])
    if not np.isfinite(e_out):  # NaN outside: no slope to interpolate on
        return t_in - t_start
    # the band's crossing, linear between the last instant outside and the first inside
    return t_out + (e_out - tol) / (e_out - e_in) * (t_in - t_out) - t_start


def compliance(t_b: float) -> float:
    """``eta_c = 1 / t_b`` [1/s] with ``1/0 = inf`` and ``1/inf = 0``."""
    if t_b == 0:
        return float("inf")
    return 1.0 / t_b


def first_contact_time(times: np.ndarray, gap: np.ndarray) -> float:
    """First instant [s] with ``gap < 0`` (penetration); ``nan`` if never."""
    hit = np.nonzero(np.asarray(gap, float) < 0)[0]
    return float(np.asarray(times, float)[hit[0]]) if hit.size else float("nan")


@dataclass(frozen=True)
class ContactStats:
    """Contact behaviour in the planned sliding phase (see module docstring)."""

    sliding_fraction: float
    force_mean: float
    force_max: float


def contact_stats(steps: np.ndarray, tau: float, gap_instants: np.ndarray,
                  times_fine: np.ndarray, gap_fine: np.ndarray,
                  force_fine: np.ndarray) -> ContactStats:
    """Sliding fraction and contact force statistics over the planned sliding steps.

    ``steps``: planned sliding steps ``s``; ``gap_instants``: ``(T+1,)`` gap at the control
    instants ``i tau`` [m]; ``times_fine``, ``gap_fine``, ``force_fine``: simulation samples
    [s], [m], [N] (force along the table normal, positive pushing the arm out).
    """
    steps = np.asarray(steps, dtype=int)
    if steps.size == 0:
        return ContactStats(0.0, 0.0, 0.0)
    gap_instants = np.asarray(gap_instants, float)
    in_contact = gap_instants[steps + 1] < 0
    t_fine = np.asarray(times_fine, float)
    window = _sliding_window(steps, tau, t_fine) & (np.asarray(gap_fine) < 0)
    forces = np.asarray(force_fine, float)[window]
    if forces.size == 0:
        return ContactStats(float(np.mean(in_contact)), 0.0, 0.0)
    return ContactStats(float(np.mean(in_contact)), float(np.mean(forces)),
                        float(np.max(forces)))


def torque_stats(u: np.ndarray) -> tuple[float, float]:
    """``(torque max, torque increment RMS over t >= 2)`` [N m] of ``u`` ``(T, n)``
    (module docstring); the RMS is ``0`` for fewer than three steps."""
    u = np.asarray(u, float)
    if u.ndim != 2 or not np.all(np.isfinite(u)):
        raise ProblemDefinitionError(f"torques of shape {u.shape} must be a finite (T, n).",
                                     term="torque_stats")
    inc = np.diff(u, axis=0)[1:]
    return float(np.max(np.abs(u))), float(np.sqrt(np.mean(inc**2))) if inc.size else 0.0


def intersample_gap_max(steps: np.ndarray, tau: float, times_fine: np.ndarray,
                        gap_fine: np.ndarray) -> float:
    """Largest table distance ``D_c`` [m] on the substeps of the planned sliding steps
    ``[s_0 tau, (s_1 + 1) tau]`` (module docstring); ``nan`` without a sliding phase."""
    steps = np.asarray(steps, dtype=int)
    if steps.size == 0:
        return float("nan")
    window = _sliding_window(steps, tau, np.asarray(times_fine, float))
    return float(np.max(np.asarray(gap_fine, float)[window]))


def _sliding_window(steps: np.ndarray, tau: float, t_fine: np.ndarray) -> np.ndarray:
    """``(N,)`` bool: the substeps of the planned sliding periods ``[s_0 tau, (s_1+1) tau]``
    (``steps`` non-empty)."""
    return (t_fine >= steps[0] * tau - 1e-12) & (t_fine <= (steps[-1] + 1) * tau + 1e-12)


def measured_prefix(q0: np.ndarray, dq0: np.ndarray, tau: float, k: int = 2) -> np.ndarray:
    """Prefix ``x_{-k:-1}`` from the measured state at time 0 (backward differences).

    ``x_{-1-j} = q0 - j tau dq0``; shape ``(k, n)``.
    """
    q0 = np.asarray(q0, float)
    dq0 = np.asarray(dq0, float)
    return np.array([q0 - j * tau * dq0 for j in range(k - 1, -1, -1)])


def closed_loop_cost(problem, q_instants: np.ndarray, dq0: np.ndarray, tau: float) -> float:
    """The task cost of the measured trajectory (module docstring).

    ``problem``: the task's :class:`~acmpc_lib.komo.KOMOProblem` (only its cost terms are
    used); ``q_instants``: ``(T+1, n)`` measured positions at ``i tau``; ``dq0``: ``(n,)``
    measured velocity at time 0.
    """
    q_instants = np.asarray(q_instants, float)
    if q_instants.shape != (problem.T + 1, problem.n):
        raise ProblemDefinitionError(
            f"measured positions have shape {q_instants.shape}, expected (T+1, n) = "
            f"({problem.T + 1}, {problem.n}).", term="closed_loop_cost")
    from acmpc_lib.komo.terms import TermKind

    cost_terms = [term for term in problem.terms if term.kind is TermKind.COST]
    prefix = measured_prefix(q_instants[0], dq0, tau, problem.k)
    return problem.with_terms(cost_terms, prefix=prefix).cost(q_instants[1:])
