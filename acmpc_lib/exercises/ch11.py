"""Exercise checks of chapter 11 (ACMPC against nonlinear MPC: what the linearisation drops).

Both exercises ask for a function. Each check calls it at the check's own fixed inputs in the
student's kernel and hands the returned values over (:func:`~acmpc_lib.exercises.judged_by`);
a pure ``judge_...`` function decides on those values, in the kernel for the student's
feedback and again in the grader's process. Both are checked on the
chapter's task: :class:`~acmpc_lib.tasks.sliding.TaskConfig` (its arm, table height and
``xi``).

* 11.1 :func:`check_dropped_curvature` - the part of the Hessian of ``xi D_c(q)^2`` that the
  Gauss-Newton model leaves out, at :data:`CHECK_CONFIGURATIONS`.
* 11.2 :func:`check_second_order_distance` - the table distance ``D_c(q)`` predicted to second
  order from derivatives at ``q_bar``, at :data:`CHECK_PAIRS`.

In a grading kernel (:func:`~acmpc_lib.exercises.grader_seed` is not ``None``) each check also
calls the function at inputs drawn from the grader's seed, of the same kind as the fixed ones:
:func:`draw_configurations` and :func:`draw_pairs`. The grader draws them again from the seed
it chose and judges the values there, so answers written down for the fixed inputs do not
score.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from acmpc_lib.errors import ACMPCError
from acmpc_lib.exercises import (
    ExerciseFeedback,
    correct,
    evaluate_student,
    grader_seed,
    judged_by,
    not_yet,
)
from acmpc_lib.exercises.answers import AnswerError, parse_array, parse_number, recorded_value

#: Configurations [rad] at which 11.1 is checked: above, on and below the table (default arm).
CHECK_CONFIGURATIONS = np.array([[1.3, -0.26], [0.78, 0.2], [0.3, 0.9], [-0.4, 1.2],
                                 [0.05, 0.4]])
#: ``(q_bar, q)`` pairs [rad] at which 11.2 is checked: four answers within 0.1 rad of the
#: linearisation point and one 0.32 rad away (like ACMPC's first answers when the arm starts
#: off the plan), where the third-order rest is a fifth of the second-order term.
CHECK_PAIRS = np.array([[[1.3, -0.26], [1.33, -0.28]], [[0.78, 0.2], [0.73, 0.26]],
                        [[0.3, 0.9], [0.38, 0.94]], [[-0.4, 1.2], [-0.34, 1.11]],
                        [[0.78, 0.2], [1.03, 0.4]]])
#: 11.2 tolerance: share of the second-order term by which an estimate may miss the model
#: (rounding and finite-difference derivatives stay far below it; the true distance misses
#: it at the far pair).
TAYLOR_TOL = 0.02
#: the box ``[[q1_low, q1_high], [q2_low, q2_high]]`` [rad] the hidden inputs are drawn from:
#: that of the fixed configurations, a little wider
DRAW_BOX = np.array([[-0.5, 1.4], [-0.3, 1.3]])
#: 11.1: a configuration is "on the table" for ``DRAW_ON_TABLE[0] <= |D_c| <= DRAW_ON_TABLE[1]``
#: [m] (like the fixed 1.6 cm one; not closer, where the dropped part vanishes below the
#: check's absolute tolerance and any matrix near zero would pass); above and below beyond it
DRAW_ON_TABLE = (1e-3, 0.02)
#: 11.2: the distances ``|q - q_bar|`` [rad] of the drawn pairs: four near, one far
DRAW_NEAR, DRAW_FAR = (0.03, 0.11), (0.25, 0.35)
#: 11.2: smallest second-order term [m] of a drawn pair (below it the models coincide)
DRAW_MIN_QUAD = 1e-5
#: most candidates a draw tries before it gives up (a few dozen are needed)
DRAW_TRIES = 100_000


def _course_task() -> tuple[Any, float, float]:
    """The chapter's arm, table height [m] and ``xi`` (a fresh default task config)."""
    from acmpc_lib.tasks.sliding import TaskConfig

    c = TaskConfig()
    return c.arm, float(c.table_height), float(c.xi)


def _candidate(rng: np.random.Generator) -> np.ndarray:
    """A configuration ``(2,)`` [rad] uniform in :data:`DRAW_BOX`, rounded to 1 mrad."""
    return np.round(rng.uniform(DRAW_BOX[:, 0], DRAW_BOX[:, 1]), 3)


def _draw_failed(what: str) -> ACMPCError:
    return ACMPCError(f"no {what} found in {DRAW_TRIES} candidates of DRAW_BOX",
                      hint="the box or the task changed: widen DRAW_BOX.")


def draw_configurations(seed: int) -> np.ndarray:
    """11.1's hidden inputs: ``(5, 2)`` configurations [rad] drawn from ``seed`` in
    :data:`DRAW_BOX` (rounded to 1 mrad), on the chapter's task: two above the table
    (``D_c > 0.02`` m), one on it (``|D_c|`` in :data:`DRAW_ON_TABLE`) and two below, in this
    order, as :data:`CHECK_CONFIGURATIONS` has them. The same seed gives the same
    configurations."""
    rng = np.random.default_rng([int(seed), 111])
    arm, table_height, _ = _course_task()
    low, high = DRAW_ON_TABLE
    wanted = [lambda d: d > high, lambda d: d > high, lambda d: low <= abs(d) <= high,
              lambda d: d < -high, lambda d: d < -high]
    out = []
    for keep in wanted:
        for _ in range(DRAW_TRIES):
            q = _candidate(rng)
            if keep(float(arm.table_distance(q, table_height))):
                out.append(q)
                break
        else:
            raise _draw_failed("configuration at the wanted table distance")
    return np.array(out)


def draw_pairs(seed: int) -> np.ndarray:
    """11.2's hidden inputs: ``(5, 2, 2)`` pairs ``(q_bar, q)`` [rad] drawn from ``seed``:
    ``q_bar`` uniform in :data:`DRAW_BOX`, ``q`` in a uniform direction at a distance in
    :data:`DRAW_NEAR` (four pairs) or :data:`DRAW_FAR` (the last), both rounded to 1 mrad, as
    :data:`CHECK_PAIRS` has them. A pair is kept only where the check can tell the answers
    apart: a second-order term of at least :data:`DRAW_MIN_QUAD` and a true distance that
    differs from the linear model by at least half that term; at the far pair the true
    distance also misses the second-order model by 2.5 times the tolerance (so it cannot pass
    for it). The same seed gives the same pairs."""
    rng = np.random.default_rng([int(seed), 112])
    arm, table_height, _ = _course_task()
    out = []
    for radii in [DRAW_NEAR] * 4 + [DRAW_FAR]:
        for _ in range(DRAW_TRIES):
            q_bar = _candidate(rng)
            angle, radius = rng.uniform(0.0, 2 * np.pi), rng.uniform(*radii)
            q = np.round(q_bar + radius * np.array([np.cos(angle), np.sin(angle)]), 3)
            d = q - q_bar
            true = float(arm.table_distance(q, table_height))
            lin = float(arm.table_distance(q_bar, table_height)
                        + np.asarray(arm.table_distance_jacobian(q_bar), float) @ d)
            quad = 0.5 * float(d @ np.asarray(arm.table_distance_hessian(q_bar), float) @ d)
            told = abs(quad) >= DRAW_MIN_QUAD and abs(true - lin) >= 0.5 * abs(quad)
            if told and (radii is not DRAW_FAR
                         or abs(true - lin - quad) >= 2.5 * TAYLOR_TOL * abs(quad)):
                out.append([q_bar, q])
                break
        else:
            raise _draw_failed("pair the check can judge")
    return np.array(out)


def _seed_or_none(seed: Any) -> int | None:
    """The seed of a payload (``None``, or a non-negative integer), as a ValueError else."""
    if seed is None:
        return None
    if type(seed) is not int or seed < 0:
        raise ValueError(f"the seed of the hidden inputs is {seed!r}, not a non-negative integer")
    return seed


def _configurations(seed: Any) -> np.ndarray:
    """11.1's inputs: the fixed ones, and the hidden ones drawn from ``seed`` (if any)."""
    seed = _seed_or_none(seed)
    return CHECK_CONFIGURATIONS if seed is None else np.concatenate(
        [CHECK_CONFIGURATIONS, draw_configurations(seed)])


def _pairs(seed: Any) -> np.ndarray:
    """11.2's inputs: the fixed pairs, and the hidden ones drawn from ``seed`` (if any)."""
    seed = _seed_or_none(seed)
    return CHECK_PAIRS if seed is None else np.concatenate([CHECK_PAIRS, draw_pairs(seed)])


def _full_hessian(arm: Any, table_height: float, xi: float, q: np.ndarray,
                  h: float = 1e-6) -> np.ndarray:
    """Hessian of ``xi D_c(q)^2`` by central differences of its analytic gradient."""
    def grad(p: np.ndarray) -> np.ndarray:
        d = float(arm.table_distance(p, table_height))
        return 2.0 * xi * d * np.asarray(arm.table_distance_jacobian(p), float)

    H = np.empty((2, 2))
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        H[:, j] = (grad(q + e) - grad(q - e)) / (2 * h)
    return 0.5 * (H + H.T)


def _evaluations(records: Any, n: int, ex: str) -> list | ExerciseFeedback:
    if not isinstance(records, list) or len(records) != n:
        got = len(records) if isinstance(records, list) else "no"
        return not_yet(ex, f"the check's data holds {got} results of your function, not {n}.",
                       "run the check cell again, unchanged.")
    return records


DROPPED_HINT = ("differentiate xi D_c(q)^2 twice (product rule) and compare with the Hessian "
                "of its Gauss-Newton model, the residual sqrt(xi) D_c linearised (section 'Two "
                "ways to solve one step'); arm.table_distance, table_distance_jacobian and "
                "table_distance_hessian give D_c and its derivatives.")


def judge_dropped_curvature(evaluations: list, seed: int | None = None) -> ExerciseFeedback:
    """11.1 on the returned values: ``evaluations`` are the
    :func:`~acmpc_lib.exercises.evaluate_student` records of ``dropped(q)`` at
    :data:`CHECK_CONFIGURATIONS`, then (``seed`` not ``None``) at
    ``draw_configurations(seed)``. Each must be a ``(2, 2)`` array equal (to ``1e-5`` of its
    largest entry) to the finite-difference Hessian of ``xi D_c(q)^2`` minus the Gauss-Newton
    part, on the chapter's task. Messages describe the student's matrix, never the expected
    one."""
    ex = "11.1 the curvature Gauss-Newton drops"
    configurations = _configurations(seed)
    records = _evaluations(evaluations, len(configurations), ex)
    if isinstance(records, ExerciseFeedback):
        return records
    arm, table_height, xi = _course_task()
    for q, record in zip(configurations, records, strict=True):
        at = f"dropped({q.tolist()})"
        try:
            got = parse_array(recorded_value(record, call=at, stub="dropped(q)",
                                             returns="a 2x2 numpy array",
                                             default_hint=DROPPED_HINT), at, (2, 2))
        except AnswerError as err:
            return err.feedback(ex)
        g = np.asarray(arm.table_distance_jacobian(q), float)
        gn = 2.0 * xi * np.outer(g, g)
        want = _full_hessian(arm, table_height, xi, q) - gn
        tol = 1e-5 * max(float(np.max(np.abs(want))), 1e-12) + 1e-9
        if float(np.max(np.abs(got - want))) <= tol:
            continue
        if np.allclose(got, gn, atol=tol):
            return not_yet(ex, f"at q = {q.tolist()} you return the Gauss-Newton part.",
                           "that is the part the QP keeps; the exercise asks for the other "
                           "one.")
        if np.allclose(2 * got, want, atol=tol):
            return not_yet(ex, f"at q = {q.tolist()} your matrix is half the dropped part.",
                           "the cost is xi D_c^2: count the factors its second derivative "
                           "carries.")
        if np.allclose(-got, want, atol=tol):
            return not_yet(ex, f"at q = {q.tolist()} your matrix has the wrong sign.",
                           "D_c is the signed distance (negative below the table).")
        if np.allclose(got, want + gn, atol=tol):
            return not_yet(ex, f"at q = {q.tolist()} you return the whole Hessian of "
                           "xi D_c^2.", "remove the part Gauss-Newton keeps.")
        if not np.allclose(got, got.T, atol=tol):
            return not_yet(ex, f"at q = {q.tolist()} your matrix is not symmetric; a part "
                           "of a Hessian is.", DROPPED_HINT)
        return not_yet(ex, f"at q = {q.tolist()} your matrix is not the part Gauss-Newton "
                       "drops.", DROPPED_HINT)
    return correct(ex, "2 xi D_c(q) grad^2 D_c(q) vanishes on the table (D_c = 0) and grows "
                   "with the distance: Gauss-Newton is exact during sliding and only "
                   "approximate in free flight. So after a prefix disturbance eps the ACMPC "
                   "and NMPC steps differ by O(eps) before contact and by O(eps^2) or less "
                   "during sliding.")


@judged_by(judge_dropped_curvature, seeded=True)
def check_dropped_curvature(dropped: Callable[[np.ndarray], np.ndarray | None]) -> dict:
    """Exercise 11.1: ``dropped(q)`` returns the ``(2, 2)`` part of the Hessian of
    ``xi D_c(q)^2`` that Gauss-Newton drops, for a configuration ``q (2,)`` [rad], on the
    chapter's task (its arm, table height and ``xi``). Calls it at
    :data:`CHECK_CONFIGURATIONS` (and in a grading kernel also at the hidden
    :func:`draw_configurations` of the grader's seed) and returns
    :func:`judge_dropped_curvature`'s feedback."""
    seed = grader_seed()
    return {"evaluations": evaluate_student(dropped, [(q.copy(),) for q in
                                                      _configurations(seed)]), "seed": seed}


TAYLOR_HINT = ("estimate D_c(q) by its Taylor expansion about q_bar, up to and including the "
               "second-order term; arm.table_distance, table_distance_jacobian and "
               "table_distance_hessian give D_c's derivatives at q_bar.")


def judge_second_order_distance(evaluations: list, seed: int | None = None
                                ) -> ExerciseFeedback:
    """11.2 on the returned values: ``evaluations`` are the
    :func:`~acmpc_lib.exercises.evaluate_student` records of ``predict(q_bar, q)`` [m] at
    :data:`CHECK_PAIRS`, then (``seed`` not ``None``) at ``draw_pairs(seed)``. Each must
    equal the second-order Taylor model of ``D_c`` about
    ``q_bar`` to :data:`TAYLOR_TOL` of its second-order term, on the chapter's task."""
    ex = "11.2 the true distance of a linearised answer"
    pairs = _pairs(seed)
    records = _evaluations(evaluations, len(pairs), ex)
    if isinstance(records, ExerciseFeedback):
        return records
    arm, table_height, _ = _course_task()
    removed = []
    for (q_bar, q), record in zip(pairs, records, strict=True):
        d = q - q_bar
        at = f"predict({q_bar.tolist()}, {q.tolist()})"
        try:
            got = parse_number(recorded_value(record, call=at, stub="predict(q_bar, q)",
                                              returns="one number (metres)",
                                              default_hint=TAYLOR_HINT), at, unit=" [m]")
        except AnswerError as err:
            return err.feedback(ex)
        true = float(arm.table_distance(q, table_height))
        lin = float(arm.table_distance(q_bar, table_height)
                    + np.asarray(arm.table_distance_jacobian(q_bar), float) @ d)
        quad = 0.5 * float(d @ np.asarray(arm.table_distance_hessian(q_bar), float) @ d)
        tol = TAYLOR_TOL * abs(quad) + 1e-12
        where = f"at q_bar = {q_bar.tolist()}, q = {q.tolist()} (|q - q_bar| = " \
                f"{np.linalg.norm(d):.2f} rad)"
        if abs(got - (lin + quad)) <= tol:
            removed.append(1.0 - abs(got - true) / abs(true - lin))
            continue
        if abs(got - true) <= tol:
            return not_yet(ex, f"{where} your estimate is the true distance D_c(q) itself.",
                           "the estimate may use only what is known at q_bar (the QP has "
                           "the plan's derivatives, not the answer's distance).")
        if abs(got - lin) <= tol:
            return not_yet(ex, f"{where} your estimate is the linear model the QP used.",
                           "add the second-order term of the expansion.")
        if abs(got - (lin + 2 * quad)) <= tol:
            return not_yet(ex, f"{where} your second-order term is twice too large.",
                           "check the factor of the second-order term of a Taylor series.")
        if abs(got - (lin - quad)) <= tol:
            return not_yet(ex, f"{where} your second-order term has the wrong sign.",
                           TAYLOR_HINT)
        return not_yet(ex, f"{where} your estimate is not the second-order model about "
                       "q_bar.", TAYLOR_HINT)
    return correct(ex, f"on the {len(removed)} pairs the curvature term removes "
                   f"{100 * min(removed):.0f}-{100 * max(removed):.0f} % of the linear "
                   "model's error (the least at the far pair, where the third-order rest "
                   "matters): the gap between the table ACMPC saw and the true one is second "
                   "order in the distance from the plan, so it matters after a push, not "
                   "along the plan.")


@judged_by(judge_second_order_distance, seeded=True)
def check_second_order_distance(predict: Callable[[np.ndarray, np.ndarray], float | None]
                                ) -> dict:
    """Exercise 11.2: ``predict(q_bar, q)`` estimates the true table distance ``D_c(q)`` [m]
    of an answer ``q`` from derivatives at the linearisation point ``q_bar`` (second-order
    Taylor model), both ``(2,)`` [rad], on the chapter's task. Calls it at
    :data:`CHECK_PAIRS` (and in a grading kernel also at the hidden :func:`draw_pairs` of the
    grader's seed) and returns :func:`judge_second_order_distance`'s feedback."""
    seed = grader_seed()
    return {"evaluations": evaluate_student(predict, [(qb.copy(), q.copy())
                                                      for qb, q in _pairs(seed)]), "seed": seed}
