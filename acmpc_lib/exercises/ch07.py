"""Exercise checks of chapter 7 (closed-loop scenarios).

* 7.1 :func:`check_compliant_horizon` - pick an ACMPC horizon that lets the scenario-3
  disturbance play out for at least ``0.15 s`` (``t_b >= 0.15 s``) without full replanning.
* 7.2 :func:`check_soft_pid` - soften the PID (its bandwidth ``omega``) until its ``t_b``
  reaches ``0.2 s``, and compare what that costs against ACMPC H = 10.

Both run scenario 3 with seed 0 (one run each, well under a second).
"""

from __future__ import annotations

from acmpc_lib.exercises import ExerciseFeedback, correct, not_yet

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
    if isinstance(H, bool) or not isinstance(H, int) or H < 1:
        return not_yet(ex, f"H must be a positive integer, got {H!r}.", "try H = 5.")
    if H > MAX_SHORT_HORIZON:
        return not_yet(ex, f"H = {H} is (close to) full replanning.",
                       f"look for a horizon of at most {MAX_SHORT_HORIZON} steps.")
    m = _scenario3(f"acmpc_h{H}", H)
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
        omega = float(omega)
    except (TypeError, ValueError):
        return not_yet(ex, f"omega must be a number, got {omega!r}.", "try omega = 20.")
    if not omega > 0:
        return not_yet(ex, f"omega must be positive, got {omega}.", "try omega = 20.")
    m = _scenario3("pid", None, pid_omega=omega)
    if m.t_b < TARGET_PID_T_B:
        return not_yet(ex, f"with omega = {omega:g} rad/s the PID is back after t_b = "
                       f"{m.t_b:.2f} s.", "lower omega: K_p scales with omega^2.")
    ref = _scenario3("acmpc_h10", 10)
    verdict = ("more" if m.cost > ref.cost else "no more")
    return correct(ex, f"omega = {omega:g} rad/s: t_b = {m.t_b:.2f} s; task cost "
                   f"{m.cost:.4f} vs {ref.cost:.4f} for ACMPC H = 10 ({verdict} expensive). "
                   "A soft PID is slow, not compliant: it still steers back to the plan, "
                   "it just does it badly, which is why eta_c is no valid measure for it.")
