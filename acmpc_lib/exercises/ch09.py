"""Exercise checks of chapter 9 (the sliding extension on a misplaced table).

Both checks take the runs of :func:`acmpc_lib.studies.sliding.run_offset_study` made with the
student's :class:`~acmpc_lib.controllers.sliding_extension.SlidingExtensionConfig`.

* 9.1 :func:`check_lower_table_force` - choose the target normal force so that the arm slides
  on a table 3 cm *lower* than planned (contact >= 90 % of the planned sliding phase for every
  seed) without exceeding the force limit (plain ACMPC's largest force on the nominal table).
* 9.2 :func:`check_reconciliation_mode` - choose how the measurement is reconciled with the
  controller's table model (``"adapt"`` or ``"project"``) so that the sliding happens on a
  lower *and* on a higher table.
"""

from __future__ import annotations

from collections.abc import Sequence

from acmpc_lib.exercises import ExerciseFeedback, correct, not_yet

#: Contact share of the planned sliding phase that counts as "sliding".
MIN_FRACTION = 0.9
LOWER_TABLE = -0.03
HIGHER_TABLE = 0.05


def _worst(runs: Sequence, offset: float) -> tuple[float, float] | None:
    sel = [r for r in runs if r.controller == "acmpc_extended" and abs(r.offset - offset) < 1e-9]
    if not sel:
        return None
    return min(r.sliding_fraction for r in sel), max(r.force_max for r in sel)


def check_lower_table_force(runs: Sequence, force_limit: float) -> ExerciseFeedback:
    """9.1: slides on the table 3 cm lower, in-phase force below ``force_limit`` [N]?"""
    ex = "9.1 target force"
    w = _worst(runs, LOWER_TABLE)
    if w is None:
        return not_yet(ex, f"no run of the extension at offset {LOWER_TABLE} m.",
                       f"run run_offset_study([{LOWER_TABLE}], seeds=..., extension=cfg).")
    frac, fmax = w
    if frac < MIN_FRACTION:
        return not_yet(ex, f"in the worst seed the arm touches the table in only {frac:.0%} of "
                       "the planned sliding phase.", "a weak push lets the arm bounce off "
                       "after the impact and return late: increase target_force.")
    if fmax >= force_limit:
        return not_yet(ex, f"it slides, but the largest force {fmax:.0f} N exceeds the limit "
                       f"{force_limit:.0f} N.", "lower target_force (or raise normal_damping "
                       "a little to brake the impact).")
    return correct(ex, f"contact in {frac:.0%} of the phase (worst seed), largest force "
                   f"{fmax:.0f} N < {force_limit:.0f} N.")


def check_reconciliation_mode(runs: Sequence) -> ExerciseFeedback:
    """9.2: does the extension slide on the lower (-3 cm) and the higher (+5 cm) table?"""
    ex = "9.2 projection or adaptation"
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
