"""Exercise checks of chapter 7 (closed-loop scenarios).

* 7.1 :func:`check_compliant_horizon` - pick an ACMPC horizon that lets the scenario-3
  disturbance play out for at least ``0.15 s`` (``t_b >= 0.15 s``) without full replanning.
* 7.2 :func:`check_soft_pid` - soften the PID (its bandwidth ``omega``) until its ``t_b``
  reaches ``0.2 s``, and compare what that costs against ACMPC H = 10.

Both run scenario 3 with seed 0 (one run each, well under a second).
"""

from __future__ import annotations

import re

import numpy as np

from acmpc_lib.errors import ACMPCError
from acmpc_lib.exercises import ExerciseFeedback, correct, handover, not_yet
from acmpc_lib.exercises.answers import AnswerError, parse_integer, parse_number

#: 7.1: the settling time to reach [s] and the largest horizon that still counts as "short".
TARGET_T_B = 0.15
MAX_SHORT_HORIZON = 20
#: 7.2: the settling time the softened PID must reach [s].
TARGET_PID_T_B = 0.2


#: 7.2: the default PID bandwidth [rad/s] (2 pi 5 Hz); the exercise softens it.
DEFAULT_PID_OMEGA = 2 * np.pi * 5.0


class _RunFailed(Exception):
    """The scenario-3 run raised a library error; ``text`` says what happened in words."""

    def __init__(self, text: str, diverged: bool) -> None:
        super().__init__(text)
        self.text, self.diverged = text, diverged


def _run3(name: str, horizon: int | None, **overrides):
    """Scenario 3, seed 0: ``(metrics, joint error to the plan at the control instants,
    tolerance band [rad])``; a library error becomes :class:`_RunFailed`."""
    from acmpc_lib.studies.scenarios import error_to_plan, run_scenario, scenario_config

    config = scenario_config(3, **overrides)
    try:
        run = run_scenario(3, {name: horizon}, config, seed=0, seeds=1, n_jobs=1)
        error = error_to_plan(run.runs[name][0], "joint", run.planned.task.config.arm)
    except ACMPCError as err:
        text = str(err)
        m = re.search(r"diverged at t = (\S+) s \(RK4 substep [^)]*\): (.*?); ", text)
        if m is not None:
            raise _RunFailed(f"the simulation diverged after {float(m.group(1)):.3g} s "
                             f"({m.group(2)})", True) from err
        raise _RunFailed(f"the closed loop failed ({text})", False) from err
    return run.metrics[name][0], error, config.tolerance


def _scenario3(name: str, horizon: int | None, **overrides):
    return _run3(name, horizon, **overrides)[0]


@handover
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
    try:
        m = _scenario3(f"acmpc_h{H}", H)
    except _RunFailed as err:
        return not_yet(ex, f"with H = {H} {err.text}.",
                       "try another horizon of at most "
                       f"{MAX_SHORT_HORIZON} steps.")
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
    try:
        shorter = _scenario3(f"acmpc_h{H - 1}", H - 1) if H > 1 else None
    except _RunFailed:
        shorter = None
    extra = ("" if shorter is None or shorter.t_b < TARGET_T_B else
             f" (H = {H - 1} would also do: t_b = {shorter.t_b:.2f} s.)")
    return correct(ex, f"H = {H}: t_b = {m.t_b:.2f} s, eta_c = {m.eta_c:.1f} 1/s, task cost "
                   f"{m.cost:.4f}.{extra}")


@handover
def check_soft_pid(omega: float) -> ExerciseFeedback:
    """7.2: does the computed-torque PID (``pid_ct``) with bandwidth ``omega`` [rad/s] reach
    ``t_b >= 0.2 s`` in scenario 3? (The plain joint PID ``pid`` does not settle in the band
    at all on the smooth seam, chapter 7, so softening it asks nothing.)"""
    ex = "7.2 soft PID"
    try:
        omega = parse_number(omega, "omega", low=0.0, low_open=True, unit=" [rad/s]",
                             why="omega is the bandwidth of the PID's error dynamics.")
    except AnswerError as err:
        return err.feedback(ex)
    try:
        m, error, band = _run3("pid_ct", None, pid_omega=omega)
    except _RunFailed as err:
        if err.diverged:
            return not_yet(ex, f"with omega = {omega:g} rad/s the closed loop is unstable: "
                           f"{err.text}. Gains this stiff (omega tau = {omega * 0.01:.3g}) are "
                           "far beyond what the 10 ms zero-order hold tolerates.",
                           "the exercise softens the PID: lower omega below the default "
                           f"{DEFAULT_PID_OMEGA:.1f} rad/s.")
        return not_yet(ex, f"with omega = {omega:g} rad/s {err.text}.",
                       "try another omega below the default "
                       f"{DEFAULT_PID_OMEGA:.1f} rad/s.")
    if not np.isfinite(m.t_b):
        end, worst = float(error[-1]), float(np.max(error))
        if omega > DEFAULT_PID_OMEGA:
            return not_yet(ex, f"with omega = {omega:g} rad/s the PID is stiffer than the "
                           f"default and rings: the error to the plan grows to {worst:.2f} rad "
                           f"and is still {end:.2f} rad at the end (t_b = inf), task cost "
                           f"{m.cost:.4f}; omega tau = {omega * 0.01:.2f} is beyond what the "
                           "10 ms zero-order hold tolerates.",
                           "the exercise softens the PID: lower omega below the default "
                           f"{DEFAULT_PID_OMEGA:.1f} rad/s.")
        if end > 2.0 * band:
            return not_yet(ex, f"with omega = {omega:g} rad/s the PID never brings the arm "
                           f"back to the plan (t_b = inf: still {end:.2f} rad off at the end, "
                           f"band {band:g} rad) and the task cost is {m.cost:.4f}: that is not "
                           "a compliant controller, it is hardly a controller at all.",
                           "soften the PID until t_b reaches 0.2 s, not until it gives up: "
                           "raise omega again.")
        return not_yet(ex, f"with omega = {omega:g} rad/s the arm ends {end:.3f} rad off the "
                       f"plan, outside the {band:g} rad band, so it is never back for "
                       "good (t_b = inf): this soft a PID barely holds the arm near the "
                       "plan against the torque noise.",
                       "t_b counts only once the arm stays inside the band until the end: "
                       "try an omega a little softer or stiffer at which it ends inside.")
    if m.t_b < TARGET_PID_T_B:
        return not_yet(ex, f"with omega = {omega:g} rad/s the PID is back after t_b = "
                       f"{m.t_b:.2f} s.", "lower omega: K_p scales with omega^2.")
    try:
        ref = _scenario3("acmpc_h10", 10)
    except _RunFailed as err:  # pragma: no cover - the reference run does not depend on omega
        return correct(ex, f"omega = {omega:g} rad/s: t_b = {m.t_b:.2f} s; task cost "
                       f"{m.cost:.4f} (the ACMPC H = 10 reference run failed: {err.text}).")
    verdict = ("more" if m.cost > ref.cost else "no more")
    return correct(ex, f"omega = {omega:g} rad/s: t_b = {m.t_b:.2f} s; task cost "
                   f"{m.cost:.4f} vs {ref.cost:.4f} for ACMPC H = 10 ({verdict} expensive). "
                   "A soft PID is slow, not compliant: it still steers back to the plan, "
                   "it just does it badly, which is why eta_c is no valid measure for it.")
