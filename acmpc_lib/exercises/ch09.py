"""Exercise checks of chapter 9 (the sliding extension on a misplaced table).

9.1 takes the student's target force (and runs the study itself); 9.2 the runs of
:func:`acmpc_lib.studies.sliding.run_offset_study` made with the student's
:class:`~acmpc_lib.controllers.sliding_extension.SlidingExtensionConfig`.

* 9.1 :func:`check_lower_table_force` - choose the target normal force so that the arm slides
  on a table 3 cm *lower* than planned (contact >= 90 % of the planned sliding phase for every
  seed) without exceeding the force limit (the largest contact force the thesis reports in
  scenario 4, read from ``data/thesis_reference.json`` by the chapter).
* 9.2 :func:`check_reconciliation_mode` - choose how the measurement is reconciled with the
  controller's table model (``"adapt"`` or ``"project"``) so that the sliding happens on a
  lower *and* on a higher table.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from acmpc_lib.exercises import ExerciseFeedback, correct, handover, not_yet
from acmpc_lib.exercises.answers import AnswerError, describe, parse_number

#: Contact share of the planned sliding phase that counts as "sliding".
MIN_FRACTION = 0.9
LOWER_TABLE = -0.03
HIGHER_TABLE = 0.05


def _runs(runs: Any) -> list:
    """``runs`` as a list of offset runs, or an :class:`AnswerError` naming what it is."""
    if isinstance(runs, (str, bytes)) or not isinstance(runs, Sequence) or not all(
            hasattr(r, "sliding_fraction") and hasattr(r, "force_max") for r in runs):
        raise AnswerError(f"runs is {describe(runs)}, not a list of offset runs.",
                          "pass what run_offset_study(...) returns.")
    bad = [r for r in runs if not (np.isfinite(r.sliding_fraction) and np.isfinite(r.force_max))]
    if bad:
        raise AnswerError(f"a run (offset {bad[0].offset:+g} m, seed {bad[0].seed}) has a "
                          "non-finite contact share or force: the simulation failed.",
                          "re-run the study; if it persists, go back to the default settings.")
    return list(runs)


def _worst(runs: Sequence, offset: float) -> tuple[float, float] | None:
    sel = [r for r in runs if r.controller == "acmpc_extended" and abs(r.offset - offset) < 1e-9]
    if not sel:
        return None
    return min(r.sliding_fraction for r in sel), max(r.force_max for r in sel)


#: Largest target force the check simulates [N]: a hundred times the default regulator's,
#: far beyond any push that keeps the arm on a table (the simulator's bound is 200 kN).
TARGET_FORCE_MAX = 1.5e5


@handover
def check_lower_table_force(answer: Any, force_limit: float, *, extension: Any = None,
                            seeds: Sequence[int] = (0, 1, 2)) -> ExerciseFeedback:
    """9.1: slides on the table 3 cm lower, in-phase force below ``force_limit`` [N]?

    ``answer``: the student's ``target_force`` [N] (the check then runs
    :func:`~acmpc_lib.studies.sliding.run_offset_study` at -3 cm for ``seeds`` itself, so that
    any answer, a string, NaN, a huge or diverging push, gets a verdict), or the runs of such
    a study. ``extension`` (optional, the :class:`SlidingExtensionConfig` of given runs) lets
    the check name a target force that is itself above the limit.
    """
    ex = "9.1 target force"
    try:
        force_limit = parse_number(force_limit, "force_limit", low=0.0, low_open=True,
                                   unit=" [N]")
        if isinstance(answer, Sequence) and not isinstance(answer, (str, bytes)):
            runs, target = _runs(answer), None
            if extension is not None:
                target = parse_number(getattr(extension, "target_force", None),
                                      "target_force", low=0.0, unit=" [N]")
        else:
            target = parse_number(answer, "target_force", low=0.0, high=TARGET_FORCE_MAX,
                                  unit=" [N]", why="it is the normal force the regulator "
                                  "pushes the arm onto the table with.")
            runs = None
    except AnswerError as err:
        return err.feedback(ex)
    if runs is None and target < force_limit:
        from acmpc_lib.controllers.sliding_extension import SlidingExtensionConfig
        from acmpc_lib.errors import ACMPCError
        from acmpc_lib.studies.sliding import run_offset_study

        try:
            runs = run_offset_study([LOWER_TABLE], tuple(seeds),
                                    extension=SlidingExtensionConfig(target_force=target))
        except ACMPCError as err:
            return not_yet(ex, f"with target_force = {target:g} N the closed loop fails: "
                           f"{err}.", "a push this hard throws the arm off the table; lower "
                           "target_force.")
    if target is not None and target >= force_limit:
        return not_yet(ex, f"target_force = {target:g} N is itself above the force limit "
                       f"{force_limit:.0f} N: the extension would press harder than allowed "
                       "even if it slid perfectly.", "choose a target below the limit.")
    w = _worst(runs, LOWER_TABLE)
    if w is None:
        return not_yet(ex, f"no run of the extension at offset {LOWER_TABLE} m.",
                       f"run run_offset_study([{LOWER_TABLE}], seeds=..., extension=cfg).")
    frac, fmax = w
    if frac < MIN_FRACTION and fmax >= force_limit:
        return not_yet(ex, f"the push is too hard: the largest force {fmax:.0f} N exceeds the "
                       f"limit {force_limit:.0f} N, and the hard impact throws the arm off "
                       f"the table (contact in only {frac:.0%} of the planned phase in the "
                       "worst seed).", "lower target_force.")
    if frac < MIN_FRACTION:
        return not_yet(ex, f"in the worst seed the arm touches the table in only {frac:.0%} of "
                       "the planned sliding phase, with forces below the limit "
                       f"({fmax:.0f} N < {force_limit:.0f} N).", "a weak push brings the arm "
                       "down too slowly, or lets it bounce off after the impact: increase "
                       "target_force.")
    if fmax >= force_limit:
        return not_yet(ex, f"it slides, but the largest force {fmax:.0f} N exceeds the limit "
                       f"{force_limit:.0f} N.", "lower target_force: the push adds to the "
                       "impact.")
    return correct(ex, f"contact in {frac:.0%} of the phase (worst seed), largest force "
                   f"{fmax:.0f} N < {force_limit:.0f} N.")


def check_reconciliation_mode(runs: Sequence) -> ExerciseFeedback:
    """9.2: does the extension slide on the lower (-3 cm) and the higher (+5 cm) table?"""
    ex = "9.2 projection or adaptation"
    try:
        runs = _runs(runs)
    except AnswerError as err:
        return err.feedback(ex)
    low, high = _worst(runs, LOWER_TABLE), _worst(runs, HIGHER_TABLE)
    if low is None or high is None:
        return not_yet(ex, f"need runs of the extension at {LOWER_TABLE} and {HIGHER_TABLE} m.",
                       f"run run_offset_study([{LOWER_TABLE}, {HIGHER_TABLE}], ...).")
    if low[0] >= MIN_FRACTION and high[0] >= MIN_FRACTION:
        return correct(ex, f"contact {low[0]:.0%} (lower table) and {high[0]:.0%} (higher "
                       "table): projecting the measurement onto the model's surface hides "
                       "the normal error from the MPC, so it never fights the push.")
    if low[0] < MIN_FRACTION:
        return not_yet(ex, f"on the lower table the arm touches it in only {low[0]:.0%} of the "
                       "phase.", "adapting the table height needs a first contact; on a lower "
                       "table the MPC holds the arm at the planned height and the contact "
                       "never comes. Which mode does not wait for a contact?")
    return not_yet(ex, f"on the higher table contact only {high[0]:.0%} of the phase.",
                   "check target_force and lead_steps.")
