"""Chapter 7 exercise checks: a correct and a typical wrong answer each."""

from __future__ import annotations

from acmpc_lib.exercises.ch07 import check_compliant_horizon, check_soft_pid


def test_compliant_horizon():
    assert check_compliant_horizon(10).solved
    for wrong in (1, 2, 50, 0, "5"):
        fb = check_compliant_horizon(wrong)
        assert not fb.solved and "Not yet solved" in fb.message


def test_soft_pid():
    assert check_soft_pid(10.0).solved
    for wrong in (2 * 3.14159 * 5, 60.0, -1.0, "x"):
        fb = check_soft_pid(wrong)
        assert not fb.solved and "Hint" in fb.message
