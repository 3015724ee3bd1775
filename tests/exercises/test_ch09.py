"""Exercise checks of chapter 9 get a right and a typical wrong answer (synthetic runs)."""

import numpy as np

from acmpc_lib.exercises.ch09 import check_lower_table_force, check_reconciliation_mode
from acmpc_lib.studies.sliding import OffsetRun


def _run(offset, fraction, fmax, seed=0):
    return OffsetRun("acmpc_extended", offset, seed, fraction, 0.5 * fmax, fmax, fmax, 0.05,
                     0.01, np.zeros(1), np.zeros(1))


def test_lower_table_force():
    good = [_run(-0.03, 0.96, 2700.0, s) for s in range(3)]
    assert check_lower_table_force(good, force_limit=10000.0).solved
    weak = [_run(-0.03, 0.81, 1800.0), _run(-0.03, 0.96, 1800.0, 1)]  # one seed bounces
    fb = check_lower_table_force(weak, force_limit=10000.0)
    assert not fb.solved and "increase target_force" in fb.message
    assert not check_lower_table_force(good, force_limit=2000.0).solved  # too hard a push


def test_reconciliation_mode():
    project = [_run(-0.03, 0.96, 2700.0), _run(0.05, 1.0, 1700.0)]
    assert check_reconciliation_mode(project).solved
    adapt = [_run(-0.03, 0.0, 0.0), _run(0.05, 1.0, 1650.0)]  # the lower table is never found
    fb = check_reconciliation_mode(adapt)
    assert not fb.solved and "lower table" in fb.message
    assert not check_reconciliation_mode(project[:1]).solved
