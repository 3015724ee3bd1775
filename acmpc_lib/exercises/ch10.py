"""Exercise checks of chapter 10 (solvers and speed: the QP of one ACMPC step).

10.1 asks for a function of the horizon. Outside grading its check calls it at the horizons of
the step QPs the chapter hands in (which the student sees); in a grading kernel also at
horizons drawn from the grader's seed between them (:func:`draw_horizons`), where the grader
compares with the QPs' sizes, which grow affinely in ``H`` below the task's end.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import qpsolvers

from acmpc_lib.bench.qp_compare import as_qp_problem, qp_size, solve_clarabel_bare
from acmpc_lib.exercises import (
    ExerciseFeedback,
    correct,
    grader_seed,
    handover,
    judged_by,
    not_yet,
)
from acmpc_lib.exercises.answers import (
    AnswerError,
    call_student,
    describe,
    parse_integer,
    parse_mapping,
    parse_number,
)

SIZE_KEYS = ("variables", "inequalities", "equalities")
#: 10.1: how many hidden horizons a grading kernel asks ``predict(H)`` for
HIDDEN_HORIZONS = 3
#: 10.1: fewest step QPs (horizons) from which the grader extrapolates the sizes at hidden
#: horizons: two always lie on a line, the third shows that the sizes are affine in H
MIN_HORIZONS_HIDDEN = 3
#: 10.2: the accuracy the exercise asks for (inf-norm distance to Clarabel) [rad].
OSQP_TOL = 1e-6
#: 10.2: an iteration budget above this would run for minutes on a slow machine.
MAX_OSQP_ITER = 1_000_000
#: 10.2: the OSQP settings a student may pass, with their valid range (low, high, integer).
OSQP_SETTINGS = {
    "eps_abs": (0.0, 1.0, False), "eps_rel": (0.0, 1.0, False),
    "eps_prim_inf": (0.0, 1.0, False), "eps_dual_inf": (0.0, 1.0, False),
    "max_iter": (1, MAX_OSQP_ITER, True), "rho": (1e-12, 1e12, False),
    "sigma": (1e-12, 1e12, False), "alpha": (1e-6, 2.0 - 1e-6, False),
    "time_limit": (0.0, 600.0, False), "polish_refine_iter": (0, 100, True),
    "adaptive_rho_interval": (0, MAX_OSQP_ITER, True), "scaling": (0, 100, True),
}
OSQP_FLAGS = ("polish", "polishing", "adaptive_rho", "warm_starting", "scaled_termination",
              "check_termination", "verbose")


def _horizons(qps: Any) -> list[int]:
    """The integer horizons (keys) of ``qps``, increasing (other keys are left out)."""
    if not isinstance(qps, Mapping):
        return []
    return sorted({int(h) for h in qps
                   if isinstance(h, (int, np.integer)) and not isinstance(h, bool)})


def draw_horizons(seed: int, horizons: Sequence[int]) -> list[int]:
    """10.1's hidden inputs: up to :data:`HIDDEN_HORIZONS` distinct horizons drawn from
    ``seed``, uniformly among the integers between ``min(horizons)`` and ``max(horizons)`` that
    are not in ``horizons`` (those of the step QPs, which the student sees), increasing. Empty
    when there is no such integer. The same seed and horizons give the same draw."""
    hs = sorted({int(h) for h in horizons})
    candidates = [h for h in range(hs[0], hs[-1] + 1) if h not in hs] if hs else []
    k = min(HIDDEN_HORIZONS, len(candidates))
    if k == 0:
        return []
    rng = np.random.default_rng([int(seed), 101])
    return sorted(int(h) for h in rng.choice(candidates, size=k, replace=False))


def _affine_sizes(actual: dict[int, dict[str, int]], hidden: list[int]
                  ) -> dict[int, dict[str, int]] | None:
    """The sizes at ``hidden`` horizons on the line through the measured ``actual`` ones (by
    horizon), or ``None`` when the measured sizes are not affine in ``H`` with integer values
    in between (then the sizes at other horizons cannot be known from these QPs)."""
    lo, hi = min(actual), max(actual)
    out: dict[int, dict[str, int]] = {}
    for H in sorted(set(actual) | set(hidden)):
        sizes = {}
        for k in SIZE_KEYS:
            num = actual[lo][k] * (hi - H) + actual[hi][k] * (H - lo)
            if num % (hi - lo):
                return None
            sizes[k] = num // (hi - lo)
        if H in actual and sizes != actual[H]:
            return None
        out[H] = sizes
    return {H: out[H] for H in hidden}


def judge_qp_size(predictions: list, qps: Mapping[int, Any],
                  error: list | None = None, seed: int | None = None) -> ExerciseFeedback:
    """Exercise 10.1, the judgement (pure: the grader runs it on the handed-over data).

    ``predictions``: what :func:`check_qp_size` collected, per horizon of ``qps`` in
    increasing order: ``[H, {"sizes": {...}}]`` (the three integers predicted) or
    ``[H, {"error": [message, hint]}]`` for a prediction that could not be read (collection
    stops there). ``qps``: the step QPs by horizon (their matrices); their sizes are computed
    here. ``error``: ``[message, hint]`` when ``predict`` is not a function. ``seed``: the
    grader's seed; the predictions must then also hold the :func:`draw_horizons` of it, which
    are compared with the QPs' sizes extended affinely (the QPs must be of at least
    :data:`MIN_HORIZONS_HIDDEN` horizons with a gap, and their sizes affine in ``H``).
    """
    ex = "10.1 size of the step QP"
    stub = "keep the def predicted_size(H): ... and return the sizes from it."
    if error is not None:
        return not_yet(ex, str(error[0]), str(error[1]))
    if not isinstance(qps, Mapping) or not qps:
        return not_yet(ex, "there are no step QPs to compare with.",
                       "pass the dict of step QPs by horizon built in the chapter.")
    given = {e[0]: e[1] for e in predictions if isinstance(e, (list, tuple)) and len(e) == 2
             and isinstance(e[1], Mapping)} if isinstance(predictions, list) else {}
    measured: dict[int, dict[str, int]] = {}
    for H in sorted(qps):
        size = qp_size(as_qp_problem(qps[H]))
        measured[H] = {"variables": size.n, "inequalities": size.m_ineq,
                       "equalities": size.m_eq}
        wrong = _wrong_prediction(ex, given, H, measured[H], stub, "")
        if wrong is not None:
            return wrong
    hs = sorted(qps)
    hidden_note = ""
    if seed is not None:
        hidden = draw_horizons(seed, _horizons(qps)) if len(_horizons(qps)) == len(qps) else []
        extended = _affine_sizes(measured, hidden) if hidden else None
        if len(qps) < MIN_HORIZONS_HIDDEN or not hidden:
            return not_yet(ex, "the grader also checks your formula at horizons it chooses "
                           "between those of the QPs, and these QPs leave none to choose.",
                           f"pass the step QPs of at least {MIN_HORIZONS_HIDDEN} horizons "
                           "with gaps between them, as the chapter's check cell does.")
        if extended is None:
            return not_yet(ex, f"the sizes of the QPs for H = {hs} do not grow affinely in H, "
                           "so the grader cannot know the size at the horizons it chooses.",
                           "pass the chapter's step QPs (all with H < T).")
        for H in hidden:
            wrong = _wrong_prediction(ex, given, H, extended[H], stub,
                                      " (a horizon the grader chose)")
            if wrong is not None:
                return wrong
        hidden_note = f" and for H = {hidden}, horizons the grader chose"
    return correct(ex, f"your formula matches the QP for H = {hs}{hidden_note}. The QP grows "
                   "linearly in H and stays banded, which is why a sparse interior-point or an "
                   "active-set solver handles even H = T in milliseconds.")


def _wrong_prediction(ex: str, given: Mapping, H: int, actual: dict[str, int], stub: str,
                      where: str) -> ExerciseFeedback | None:
    """The feedback on the prediction for horizon ``H`` against the QP's ``actual`` sizes, or
    ``None`` when it matches."""
    entry = given.get(H)
    if entry is None:
        return not_yet(ex, f"there is no prediction for H = {H}{where}.", stub)
    if "error" in entry:
        message, hint = (list(entry["error"]) + ["", ""])[:2]
        return not_yet(ex, f"{message}{where}" if where else str(message), str(hint))
    try:
        guess = {k: parse_integer(entry["sizes"][k], f"predict({H})['{k}']", low=0)
                 for k in SIZE_KEYS}
    except AnswerError as err:
        return err.feedback(ex)
    except (KeyError, TypeError):
        return not_yet(ex, f"the prediction for H = {H} could not be read.", stub)
    wrong = {k: (guess[k], actual[k]) for k in SIZE_KEYS if guess[k] != actual[k]}
    if not wrong:
        return None
    what = ", ".join(f"{k}: you said {g}, the QP has {a}" for k, (g, a) in wrong.items())
    return not_yet(ex, f"at H = {H}{where}: {what}.",
                   "each table inequality gets its own slack s, and s >= 0 is itself a row "
                   "of G; equalities only enter once the horizon reaches the end of the task.")


@judged_by(judge_qp_size, seeded=True)
def check_qp_size(predict: Callable[[int], Mapping[str, int] | None],
                  qps: Mapping[int, Any]) -> dict:
    """Exercise 10.1: predict the size of the step QP at ``t = 0`` from the horizon ``H < T``.

    ``predict(H)`` returns ``{"variables": ..., "inequalities": ..., "equalities": ...}``
    (rows of ``G`` and of ``A``); ``qps`` maps each ``H`` to its step QP (a ``StepQP`` or a
    ``qpsolvers.Problem``). Solved when every prediction matches.

    This part runs in the student's kernel: it calls ``predict`` at the horizons of ``qps``
    (in a grading kernel also at the hidden :func:`draw_horizons` of the grader's seed) and
    hands the values (and the QPs' matrices) to :func:`judge_qp_size`, which decides.
    """
    qps = dict(qps) if isinstance(qps, Mapping) else {}
    seed = grader_seed()
    hidden = draw_horizons(seed, _horizons(qps)) if seed is not None else []
    if not callable(predict):
        return {"predictions": [], "qps": qps, "seed": seed, "error": [
            f"predicted_size is {describe(predict)}, not a function of H.",
            "keep the def predicted_size(H): ... and return the sizes from it."]}
    predictions: list = []
    for H in sorted(qps) + [h for h in hidden if h not in qps]:
        try:
            guess = call_student(predict, (H,), call=f"predict({H})", stub="predict(H)",
                                 returns="a dict with the three sizes as integers",
                                 default_hint="count what one step decides: H configurations "
                                 "of n = 2 joint angles, plus what the table inequalities "
                                 "need.")
            if not isinstance(guess, Mapping):
                raise AnswerError(f"predict({H}) returns {describe(guess)}, not a dict.",
                                  f"return a dict with the keys {list(SIZE_KEYS)}.")
            missing = [k for k in SIZE_KEYS if k not in guess]
            if missing:
                raise AnswerError(f"predict({H}) has no entry {missing}.",
                                  f"return the keys {list(SIZE_KEYS)}.")
            sizes = {k: parse_integer(guess[k], f"predict({H})['{k}']", low=0)
                     for k in SIZE_KEYS}
        except AnswerError as err:
            predictions.append([H, {"error": [err.message, err.hint]}])
            break
        predictions.append([H, {"sizes": sizes}])
    return {"predictions": predictions, "qps": qps, "seed": seed}


@handover
def check_osqp_accuracy(problem: Any, settings: Mapping[str, Any], *,
                        tol: float = 1e-6) -> ExerciseFeedback:
    """Exercise 10.2: settings with which OSQP agrees with Clarabel to ``tol`` (inf-norm).

    ``problem`` is a step QP (``StepQP`` or ``qpsolvers.Problem``); ``settings`` are OSQP
    options passed through qpsolvers (``eps_abs``, ``eps_rel``, ``max_iter``, ...).
    """
    ex = "10.2 OSQP accuracy"
    try:
        tol = parse_number(tol, "tol", low=0.0, low_open=True)
        settings = parse_mapping(settings, "osqp_settings")
        settings = _osqp_settings(settings)
    except AnswerError as err:
        return err.feedback(ex)
    if tol > OSQP_TOL:
        return not_yet(ex, f"tol = {tol:g}: the exercise asks for agreement to {OSQP_TOL:g}.",
                       "leave tol out.")
    if "osqp" not in qpsolvers.available_solvers:
        return not_yet(ex, "OSQP is not installed here.", "pip install -r environment.txt.")
    pb = as_qp_problem(problem)
    x_ref, _, _ = solve_clarabel_bare(pb)
    err, iters, fail = _osqp_error(pb, settings, x_ref)
    if fail:
        return not_yet(ex, fail, "raise max_iter when you tighten the tolerances.")
    if err > tol:
        return not_yet(ex, f"OSQP's answer is {err:.1e} away from Clarabel's (in rad), more "
                       f"than {tol:g}; it stopped after {iters} iterations.",
                       "OSQP is a first-order method that stops at eps_abs/eps_rel "
                       "(default 1e-3): tighten both and allow more iterations.")
    polish = [k for k in ("polish", "polishing") if settings.get(k)]
    if polish:
        plain = {k: v for k, v in settings.items() if k not in polish}
        err_plain, iters_plain, _ = _osqp_error(pb, plain, x_ref)
        if not err_plain <= tol:
            return not_yet(ex, f"the answer is accurate ({err:.1e}) only because polishing "
                           f"happened to guess the active set of this QP; OSQP's own "
                           f"iterations stopped {err_plain:.1e} away after {iters_plain} "
                           "iterations. On the next QP polishing may fail and OSQP would "
                           "silently return the loose answer.",
                           "make OSQP's stopping criteria (eps_abs, eps_rel) ask for the "
                           "accuracy you need; polishing is a bonus, not a guarantee.")
    return correct(ex, f"OSQP now agrees with Clarabel to {err:.1e} after {iters} iterations. "
                   "First-order methods pay for accuracy in iterations; an interior point "
                   "or active-set solver gets there in a few factorizations.")


def _osqp_settings(settings: dict) -> dict:
    """Validated OSQP settings (names and ranges), as an :class:`AnswerError` otherwise."""
    out: dict[str, Any] = {}
    for key, value in settings.items():
        if key in OSQP_FLAGS:
            if not isinstance(value, (bool, np.bool_, int)) or value not in (0, 1):
                raise AnswerError(f"osqp_settings['{key}'] = {describe(value)} is not "
                                  "True or False.", f"set '{key}' to True or False.")
            out[key] = bool(value)
        elif key in OSQP_SETTINGS:
            low, high, integer = OSQP_SETTINGS[key]
            parse = parse_integer if integer else parse_number
            out[key] = parse(value, f"osqp_settings['{key}']", low=low, high=high)
        else:
            raise AnswerError(f"'{key}' is not an OSQP setting.",
                              "the accuracy settings are eps_abs, eps_rel and max_iter "
                              "(see https://osqp.org/docs/interfaces/solver_settings.html).")
    if out.get("eps_abs", 1.0) == 0.0 and out.get("eps_rel", 1.0) == 0.0:
        raise AnswerError("eps_abs = eps_rel = 0 asks for an exact answer, which a first-order "
                          "method never reaches: OSQP would run until max_iter.",
                          "ask for a small positive tolerance instead.")
    return out


def _osqp_error(pb: Any, settings: dict, x_ref: np.ndarray) -> tuple[float, Any, str | None]:
    """OSQP's distance to ``x_ref``, its iterations, and a failure message (or ``None``)."""
    settings = dict(settings)
    if "polish" in settings:  # OSQP >= 1 calls it "polishing" and warns about the old name
        settings["polishing"] = settings.pop("polish")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PendingDeprecationWarning)  # raise_error default
            sol = qpsolvers.solve_problem(pb, solver="osqp", **settings)
    except Exception as exc:  # OSQP raises its own exception types with numeric codes
        return np.inf, None, (f"OSQP refused these settings ({type(exc).__name__}: {exc}); "
                              "check that every value is in its valid range.")
    if not sol.found or sol.x is None:
        return np.inf, None, "OSQP did not report a solution with these settings."
    info = sol.extras.get("info") if isinstance(sol.extras, dict) else None
    return float(np.max(np.abs(sol.x - x_ref))), getattr(info, "iter", None), None
