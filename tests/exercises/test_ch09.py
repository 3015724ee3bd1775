"""Exercise checks of chapter 9 get a right and a typical wrong answer (synthetic runs)."""

import numpy as np

from acmpc_lib.exercises.ch09 import check_lower_table_force, check_reconciliation_mode
from acmpc_lib.studies.sliding import OffsetRun


def _run(offset, fraction, fmax, seed=0):
    return OffsetRun("acmpc_extended", offset, seed, fraction, 0.5 * fmax, fmax, fmax, 0.05,
                     0.01, np.zeros(1), np.zeros(1))


def test_lower_table_force():
    good = [_run(-0.03, 0.96, 2700.0, s) for s in range(3)]
    fb = check_lower_table_force(good, force_limit=10000.0)
    assert fb.solved and "largest force 2700 N" in fb.message
    weak = [_run(-0.03, 0.81, 1800.0), _run(-0.03, 0.96, 1800.0, 1)]  # one seed bounces
    fb = check_lower_table_force(weak, force_limit=10000.0)
    assert not fb.solved and "increase target_force" in fb.message
    fb = check_lower_table_force(good, force_limit=2000.0)  # too hard a push
    assert not fb.solved and "exceeds the limit" in fb.message


def test_reconciliation_mode():
    project = [_run(-0.03, 0.96, 2700.0), _run(0.05, 1.0, 1700.0)]
    fb = check_reconciliation_mode(project)
    assert fb.solved and "projecting" in fb.message
    adapt = [_run(-0.03, 0.0, 0.0), _run(0.05, 1.0, 1650.0)]  # the lower table is never found
    fb = check_reconciliation_mode(adapt)
    assert not fb.solved and "lower table" in fb.message
    fb = check_reconciliation_mode(project[:1])
    assert not fb.solved and "need runs of the extension" in fb.message
    fb = check_reconciliation_mode([_run(-0.03, 0.96, 2700.0), _run(0.05, 0.5, 1700.0)])
    assert not fb.solved and "higher table" in fb.message


def test_lower_table_force_too_hard_is_told_to_push_less():
    # a 1e5 N target: a hard impact throws the arm off, far above the limit
    hard = [_run(-0.03, 0.4, 9e4, s) for s in range(2)]
    fb = check_lower_table_force(hard, force_limit=10000.0)
    assert not fb.solved and "too hard" in fb.message and "lower target_force" in fb.message
    assert "stiffness" not in fb.message and "increase" not in fb.message


def test_lower_table_force_target_above_limit():
    from acmpc_lib.controllers.sliding_extension import SlidingExtensionConfig

    good = [_run(-0.03, 0.96, 2700.0)]
    fb = check_lower_table_force(good, 5000.0, extension=SlidingExtensionConfig(
        target_force=1e5))
    assert not fb.solved and "itself above the force limit" in fb.message


def test_lower_table_force_malformed():
    good = [_run(-0.03, 0.96, 2700.0)]
    for limit, words in [("1e4", "string"), (np.array([1e4, 2e4]), "array"),
                         (np.nan, "not a finite")]:
        fb = check_lower_table_force(good, force_limit=limit)
        assert not fb.solved and words in fb.message and "force_limit" in fb.message
    fb = check_lower_table_force("runs", force_limit=1e4)
    assert not fb.solved and "string" in fb.message
    fb = check_lower_table_force([_run(-0.03, np.nan, 2700.0)], force_limit=1e4)
    assert not fb.solved and "non-finite" in fb.message
    fb = check_lower_table_force([_run(0.05, 0.96, 2700.0)], force_limit=1e4)
    assert not fb.solved and "no run of the extension at offset -0.03" in fb.message


def test_reconciliation_mode_malformed():
    fb = check_reconciliation_mode(np.zeros(3))
    assert not fb.solved and "array" in fb.message


def test_lower_table_force_from_the_answer_itself():
    # malformed and absurd answers get a verdict without running anything
    for bad, words in [("strong", "string"), (np.nan, "not a finite"), (1e9, "out of range"),
                       (-5.0, "out of range"), (np.array([1.0, 2.0]), "array")]:
        fb = check_lower_table_force(bad, force_limit=7000.0)
        assert not fb.solved and words in fb.message and "target_force" in fb.message
    fb = check_lower_table_force(9000.0, force_limit=7000.0)   # above the limit: not simulated
    assert not fb.solved and "itself above the force limit" in fb.message
    # a number runs the study at -3 cm: the weak default of the exercise cell does not slide
    fb = check_lower_table_force(100.0, force_limit=7000.0, seeds=(0,))
    assert not fb.solved and "increase target_force" in fb.message
