"""Chapter 7 exercise checks: the correct answer in every form, wrong, absurd, malformed."""

from __future__ import annotations

import re

import numpy as np
import pytest

from acmpc_lib.exercises.ch07 import check_compliant_horizon, check_soft_pid


@pytest.mark.parametrize("H", [10, np.int64(10), 10.0])
def test_compliant_horizon_accepts_every_form(H):
    fb = check_compliant_horizon(H)
    assert fb.solved and "H = 10" in fb.message


def test_compliant_horizon_wrong_and_absurd():
    fb = check_compliant_horizon(2)                             # the default: too stiff
    assert not fb.solved and "too stiff" in fb.message
    fb = check_compliant_horizon(50)                            # full replanning
    assert not fb.solved and "full replanning" in fb.message
    fb = check_compliant_horizon(0)
    assert not fb.solved and "out of range" in fb.message
    fb = check_compliant_horizon(10.5)
    assert not fb.solved and "whole number" in fb.message


@pytest.mark.parametrize("bad, words", [("5", "string"), (np.array([5, 6]), "array"),
                                        (np.nan, "not a finite"), (True, "truth value")])
def test_compliant_horizon_malformed(bad, words):
    fb = check_compliant_horizon(bad)
    assert not fb.solved and words in fb.message


def test_soft_pid_correct():
    # the solution notebook's value, in the middle of the band (10 to 20 rad/s) that settles
    fb = check_soft_pid(np.float64(15.0))
    assert fb.solved and "omega = 15 rad/s" in fb.message


def test_soft_pid_wrong_and_absurd():
    fb = check_soft_pid(2 * np.pi * 5)                          # the default PID: too stiff
    assert not fb.solved and "lower omega" in fb.message
    fb = check_soft_pid(0.001)                                  # switched off: never returns
    assert not fb.solved and "t_b = inf" in fb.message and "raise omega" in fb.message
    fb = check_soft_pid(-1.0)
    assert not fb.solved and "must be > 0" in fb.message


@pytest.mark.parametrize("omega", [1e4, 100.0])
def test_soft_pid_too_stiff_never_raises(omega):
    fb = check_soft_pid(omega)                                  # the simulation diverges
    assert not fb.solved and "unstable" in fb.message and "diverged" in fb.message
    assert "lower omega" in fb.message


def test_soft_pid_just_outside_the_band():
    fb = check_soft_pid(9.5)                                    # ends just outside the band
    m = re.search(r"ends (\d\.\d+) rad off the plan, outside the 0\.05 rad band", fb.message)
    assert not fb.solved and m and 0.05 < float(m.group(1)) < 0.1, fb.message
    assert "t_b = inf" in fb.message and "hardly a controller" not in fb.message


@pytest.mark.parametrize("bad, words", [("x", "string"), (np.array([10.0, 20.0]), "array"),
                                        (np.nan, "not a finite")])
def test_soft_pid_malformed(bad, words):
    fb = check_soft_pid(bad)
    assert not fb.solved and words in fb.message and "omega" in fb.message
