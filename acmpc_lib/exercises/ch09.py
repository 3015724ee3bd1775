"""Exercise checks of chapter 9 (the sliding extension on a misplaced table).

Both checks take the student's settings (plain numbers or a word), run the study they need
themselves (:func:`acmpc_lib.studies.sliding.run_offset_study`, the extension only, the noise
seeds :data:`CHECK_SEEDS`) and hand the settings over to the grader (:func:`~acmpc_lib.
exercises.handover`), which re-runs the same study in its own process: a study's results are
never taken from the student's kernel. 9.1 runs 3 closed loops, 9.2 runs 6 (a few seconds).

* 9.1 :func:`check_lower_table_force` - choose the force law's target force and normal
  damping so that the arm slides on a table 3 cm *lower* than planned (contact >= 90 % of the
  planned sliding phase for every seed), presses with a mean force of at least
  :data:`REQUIRED_MEAN_FORCE` (more than the extension's default pushes with) and stays below
  the force limit (the largest contact force the thesis reports in scenario 4, read from
  ``data/thesis_reference.json``).
* 9.2 :func:`check_reconciliation_mode` - choose how the measurement is reconciled with the
  controller's table model (``"adapt"`` or ``"project"``) so that the sliding happens on a
  lower *and* on a higher table.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from acmpc_lib.exercises import ExerciseFeedback, correct, handover, not_yet
from acmpc_lib.exercises.answers import AnswerError, parse_choice, parse_number

#: Contact share of the planned sliding phase that counts as "sliding".
MIN_FRACTION = 0.9
LOWER_TABLE = -0.03
HIGHER_TABLE = 0.05
#: The noise seeds the checks simulate (whatever the chapter's ``SEEDS``).
CHECK_SEEDS = (0, 1, 2)
#: 9.1: the mean pressing force [N] the process needs in the planned phase (worst seed): a
#: course requirement, above the 1.5 kN the extension's default target force presses with.
REQUIRED_MEAN_FORCE = 2000.0
#: Largest target force the check simulates [N]: a hundred times the default regulator's,
#: far beyond any push that keeps the arm on a table (the simulator's bound is 200 kN).
TARGET_FORCE_MAX = 1.5e5
#: Largest normal damping the check simulates [N s/m]: fifty times the sampled damper's
#: stability bound (about 1800 N s/m, see ``SlidingExtensionConfig``).
NORMAL_DAMPING_MAX = 1e5


def force_limit() -> float:
    """The force limit of chapter 9 [N]: the largest contact force the thesis reports in
    scenario 4 (``scenario4.table_up_0.05.contact_force_max`` of the course's
    ``data/thesis_reference.json``, read on every call: beside the library's folder, else in
    the current folder or a parent of it, as the chapters look for it)."""
    from acmpc_lib.errors import ACMPCError

    name = Path("data") / "thesis_reference.json"
    places = [Path(__file__).resolve().parents[2], Path.cwd(), *Path.cwd().parents]
    path = next((d / name for d in places if (d / name).is_file()), places[0] / name)
    try:
        return float(json.loads(path.read_text())["scenario4"]["table_up_0.05"][
            "contact_force_max"])
    except (OSError, KeyError, TypeError, ValueError) as exc:
        raise ACMPCError(f"the force limit of exercise 9.1 cannot be read from {path.name}: "
                         f"{type(exc).__name__}: {exc}.",
                         hint="run the course from its folder, with data/ beside "
                         "acmpc_lib/.") from None


def _worst(runs: Sequence, offset: float) -> tuple[float, float, float] | None:
    """Worst seed of the extension at ``offset``: (least contact share, least mean force,
    largest force) [-, N, N]."""
    sel = [r for r in runs if r.controller == "acmpc_extended" and abs(r.offset - offset) < 1e-9]
    if not sel:
        return None
    return (min(r.sliding_fraction for r in sel), min(r.force_mean for r in sel),
            max(r.force_max for r in sel))


def _study(offsets: list[float], **extension: Any) -> list:
    from acmpc_lib.controllers.sliding_extension import SlidingExtensionConfig
    from acmpc_lib.studies.sliding import run_offset_study

    return run_offset_study(offsets, CHECK_SEEDS, extension=SlidingExtensionConfig(**extension),
                            controllers=("acmpc_extended",))


def _press_verdict(runs: Sequence, target_force: float, normal_damping: float,
                   limit: float) -> ExerciseFeedback:
    """9.1's verdict on the extension's runs at the lower table (see the module docstring)."""
    ex = "9.1 press harder, land no harder"
    w = _worst(runs, LOWER_TABLE)
    if w is None or not all(np.isfinite(w)):
        return not_yet(ex, "the study at the lower table gave no finite contact share or force "
                       "(the simulation failed).", "go back to the extension's defaults and "
                       "change one setting at a time.")
    frac, mean, fmax = w
    speed = (f"{target_force / normal_damping:.2g} m/s" if normal_damping > 0 else
             "unbounded with D_n = 0")
    problems, hints = [], []
    if frac < MIN_FRACTION:
        problems.append(f"the arm touches the table in only {frac:.0%} of the planned phase")
        hints.append("it arrives too late or bounces off after the impact; the approach speed "
                     "off the table is F_target / D_n (section 'The extension').")
    if fmax >= limit:
        problems.append(f"the largest force in the phase, {fmax:.0f} N, exceeds the limit "
                        f"{limit:.0f} N")
        hints.append("the peak is the impact of the arrival, and it grows with the approach "
                     f"speed F_target / D_n (here {speed}): approach more slowly "
                     "without giving up the pressing force.")
    if mean < REQUIRED_MEAN_FORCE:
        problems.append(f"the mean pressing force in the phase is {mean:.0f} N, below the "
                        f"required {REQUIRED_MEAN_FORCE:.0f} N")
        hints.append("once the arm slides, the force law presses with about F_target "
                     "(section 'The extension').")
    if problems:
        return not_yet(ex, f"with F_target = {target_force:g} N and D_n = {normal_damping:g} "
                       f"N s/m, in the worst of seeds {list(CHECK_SEEDS)} "
                       + "; ".join(problems) + ".", " ".join(hints))
    return correct(ex, f"contact in {frac:.0%} of the phase, a mean pressing force of "
                   f"{mean:.0f} N >= {REQUIRED_MEAN_FORCE:.0f} N and a largest force of "
                   f"{fmax:.0f} N < {limit:.0f} N (worst of seeds {list(CHECK_SEEDS)}): "
                   "F_target sets the pressing force, the approach speed F_target / D_n "
                   f"(here {speed}) the impact.")


@handover
def check_lower_table_force(target_force: Any, normal_damping: Any = 800.0
                            ) -> ExerciseFeedback:
    """9.1: the force law's ``target_force`` [N] and ``normal_damping`` [N s/m] for the table
    3 cm lower.

    Runs the extension (projection, these two settings, the other defaults) at -3 cm for
    :data:`CHECK_SEEDS` and asks, in the worst seed, for contact during >= 90 % of the
    planned sliding phase, a mean pressing force >= :data:`REQUIRED_MEAN_FORCE` and an
    in-phase force below :func:`force_limit`. Any answer (a string, NaN, a huge or diverging
    push) gets a verdict in words.
    """
    ex = "9.1 press harder, land no harder"
    try:
        target = parse_number(target_force, "target_force", low=0.0, low_open=True,
                              high=TARGET_FORCE_MAX, unit=" [N]", why="it is the normal force "
                              "the regulator pushes the arm onto the table with.")
        damping = parse_number(normal_damping, "normal_damping", low=0.0,
                               high=NORMAL_DAMPING_MAX, unit=" [N s/m]", why="it damps the "
                               "end-effector's normal velocity relative to the plan.")
    except AnswerError as err:
        return err.feedback(ex)
    limit = force_limit()
    from acmpc_lib.errors import ACMPCError

    try:
        runs = _study([LOWER_TABLE], target_force=target, normal_damping=damping)
    except ACMPCError as err:
        m = re.search(r"diverged at t = (\S+) s \(RK4 substep [^)]*\): (.*?); ",
                      err.bare_message)
        what = (f"the simulation diverges after {float(m.group(1)):.3g} s ({m.group(2)})" if m
                else f"{type(err).__name__}: {err.bare_message}")
        return not_yet(ex, f"with F_target = {target:g} N and D_n = {damping:g} N s/m the "
                       f"closed loop fails: {what}.", "either the damper is too stiff for a "
                       "velocity feedback sampled once per control period (the stability "
                       "bound is in the docstring of SlidingExtensionConfig), or the push is so "
                       "hard that it throws the arm off the table.")
    return _press_verdict(runs, target, damping, limit)


def _reconciliation_verdict(runs: Sequence, mode: str) -> ExerciseFeedback:
    """9.2's verdict on the extension's runs at the lower and the higher table."""
    ex = "9.2 projection or adaptation"
    low, high = _worst(runs, LOWER_TABLE), _worst(runs, HIGHER_TABLE)
    if low is None or high is None:
        return not_yet(ex, f"need runs of the extension at {LOWER_TABLE} and {HIGHER_TABLE} m.",
                       f"run run_offset_study([{LOWER_TABLE}, {HIGHER_TABLE}], ...).")
    if low[0] >= MIN_FRACTION and high[0] >= MIN_FRACTION:
        why = ("projecting the measurement onto the model's surface hides the normal error "
               "from the MPC, so it never fights the push." if mode == "project" else
               "adapting the table height found both tables.")
        return correct(ex, f"with mode = {mode!r}: contact {low[0]:.0%} (lower table) and "
                       f"{high[0]:.0%} (higher table), worst of seeds {list(CHECK_SEEDS)}: "
                       + why)
    if low[0] < MIN_FRACTION:
        return not_yet(ex, f"with mode = {mode!r} the arm touches the lower table in only "
                       f"{low[0]:.0%} of the phase (worst of seeds {list(CHECK_SEEDS)}).",
                       "what does each mode need before it changes what the MPC sees? On a "
                       "lower table the MPC holds the arm at the planned height (chapter 8).")
    return not_yet(ex, f"with mode = {mode!r} the arm touches the higher table in only "
                   f"{high[0]:.0%} of the phase (worst of seeds {list(CHECK_SEEDS)}).",
                   "what does each mode hide from the MPC once the arm presses on a table "
                   "above the planned one?")


@handover
def check_reconciliation_mode(mode: Any) -> ExerciseFeedback:
    """9.2: does the extension with ``mode`` (``"adapt"`` or ``"project"``, the other
    settings at their defaults) slide on the lower (-3 cm) and the higher (+5 cm) table, for
    every seed of :data:`CHECK_SEEDS`? Runs that study itself."""
    ex = "9.2 projection or adaptation"
    if mode is None:
        return not_yet(ex, "mode is still None: no choice yet.",
                       "set mode to 'adapt' or 'project', the one you predict works.")
    try:
        mode = parse_choice(mode, "mode", ("adapt", "project"))
    except AnswerError as err:
        return err.feedback(ex)
    return _reconciliation_verdict(_study([LOWER_TABLE, HIGHER_TABLE], mode=mode), mode)
