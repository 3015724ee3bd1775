"""Exercise checks of chapter 7 (closed-loop scenarios).

* 7.1 :func:`check_compliant_horizon` - pick an ACMPC horizon that lets the scenario-3
  disturbance play out for at least ``0.15 s`` (``t_b >= 0.15 s``) without full replanning.
* 7.2 :func:`check_soft_pid` - soften the PID (its bandwidth ``omega``) until its ``t_b``
  reaches ``0.2 s``, and compare what that costs against ACMPC H = 10.

Both run scenario 3 with seed 0 (one run each, well under a second).
"""

from __future__ import annotations

import numpy as np

from acmpc_lib.exercises import ExerciseFeedback, correct, not_yet
from acmpc_lib.exercises.answers import AnswerError, parse_integer, parse_number

#: 7.1: the settling time to reach [s] and the largest horizon that still counts as "short".
TARGET_T_B = 0.15
MAX_SHORT_HORIZON = 20
#: 7.2: the settling time the softened PID must reach [s].
TARGET_PID_T_B = 0.2


def _scenario3(name: str, horizon: int | None, **overrides):
    from acmpc_lib.studies.scenarios import run_scenario, scenario_config

    run = run_scenario(3, {name: horizon}, scenario_config(3, **overrides), seed=0, seeds=1,
                       n_jobs=1)
    return run.metrics[name][0]


def check_compliant_horizon(H: int) -> ExerciseFeedback:
    """7.1: is ``H`` a short horizon (``<= 20``) with ``t_b >= 0.15 s`` in scenario 3?"""
    ex = "7.1 compliant horizon"
    try:
        H = parse_integer(H, "H", low=1)
    except AnswerError as err:
        return err.feedback(ex)
    if H > MAX_SHORT_HORIZON:
        return not_yet(ex, f"H = {H} is (close to) full replanning.",
                       f"look for a horizon of at most {MAX_SHORT_HORIZON} steps.")
    m = _scenario3(f"acmpc_h{H}", H)
    if not np.isfinite(m.t_b):
        return not_yet(ex, f"with H = {H} the arm never comes back to the plan (t_b = inf, task "
                       f"cost {m.cost:.4f}): compliance that never ends is a lost task.",
                       "look for a horizon with which the push plays out and the arm still "
                       "returns.")
    if m.t_b < TARGET_T_B:
        return not_yet(ex, f"with H = {H} the arm is back on the plan after t_b = "
                       f"{m.t_b:.2f} s (eta_c = {m.eta_c:.1f} 1/s): too stiff.",
                       "a longer horizon lets the MPC see that returning to the plan "
                       "quickly is not needed.")
    shorter = _scenario3(f"acmpc_h{H - 1}", H - 1) if H > 1 else None
    extra = ("" if shorter is None or shorter.t_b < TARGET_T_B else
             f" (H = {H - 1} would also do: t_b = {shorter.t_b:.2f} s.)")
    return correct(ex, f"H = {H}: t_b = {m.t_b:.2f} s, eta_c = {m.eta_c:.1f} 1/s, task cost "
                   f"{m.cost:.4f}.{extra}")


def check_soft_pid(omega: float) -> ExerciseFeedback:
    """7.2: does the PID with bandwidth ``omega`` [rad/s] reach ``t_b >= 0.2 s``?"""
    ex = "7.2 soft PID"
    try:
        omega = parse_number(omega, "omega", low=0.0, low_open=True, unit=" [rad/s]",
                             why="omega is the bandwidth of the PID's error dynamics.")
    except AnswerError as err:
        return err.feedback(ex)
    m = _scenario3("pid", None, pid_omega=omega)
    if not np.isfinite(m.t_b):
        return not_yet(ex, f"with omega = {omega:g} rad/s the PID never brings the arm back to "
                       f"the plan (t_b = inf) and the task cost is {m.cost:.4f}: that is not a "
                       "compliant controller, it is hardly a controller at all.",
                       "soften the PID until t_b reaches 0.2 s, not until it gives up: raise "
                       "omega again.")
    if m.t_b < TARGET_PID_T_B:
        return not_yet(ex, f"with omega = {omega:g} rad/s the PID is back after t_b = "
                       f"{m.t_b:.2f} s.", "lower omega: K_p scales with omega^2.")
    ref = _scenario3("acmpc_h10", 10)
    verdict = ("more" if m.cost > ref.cost else "no more")
    return correct(ex, f"omega = {omega:g} rad/s: t_b = {m.t_b:.2f} s; task cost "
                   f"{m.cost:.4f} vs {ref.cost:.4f} for ACMPC H = 10 ({verdict} expensive). "
                   "A soft PID is slow, not compliant: it still steers back to the plan, "
                   "it just does it badly, which is why eta_c is no valid measure for it.")
