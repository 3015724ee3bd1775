"""Chapter 12 exercise checks: the correct answers, typical wrong ones, absurd and malformed."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio", reason="pin is pinned in environment.txt")

from acmpc_lib.exercises.ch12 import (  # noqa: E402
    PERIOD_STEP,
    check_level_tool,
    check_wipe_period,
)
from acmpc_lib.komo import AffineFeature, cost, inequality  # noqa: E402
from acmpc_lib.tasks.ur5 import START  # noqa: E402

STEPS = np.arange(50)
PITCH = np.array([[0.0, 1.0, 1.0, 1.0, 0.0, 0.0]])  # joints 2-4: the UR5's parallel axes


def _level(A=PITCH, b=(np.pi / 2,), weight=1.0, name="tool_level", times=STEPS, make=cost):
    feature = AffineFeature(np.asarray(A, float), np.asarray(b, float), order=0, n=6,
                            name=name)
    return make(name, feature, times, weight)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_level_tool_correct(sign):
    fb = check_level_tool(_level(sign * PITCH, (sign * np.pi / 2,)))
    assert fb.solved and "leans at most" in fb.message and "slides" in fb.message


def test_level_tool_too_light_and_the_wrong_quantity():
    fb = check_level_tool(_level(weight=1e-3))
    assert not fb.solved and "still leans" in fb.message and "term works" in fb.message
    fb = check_level_tool(_level(A=[[0, 1, 0, 0, 0, 0]], b=(1.0,)))  # the shoulder alone
    assert not fb.solved and "leans" in fb.message


def test_level_tool_that_fights_the_wipe():
    """Holding every joint at the start keeps the tool level and stops the sliding."""
    fb = check_level_tool(_level(A=np.eye(6), b=-np.asarray(START)))
    assert not fb.solved and "fights the wipe" in fb.message


@pytest.mark.parametrize("term, words", [
    (3.0, "not"),
    (_level(weight=0.0), "positive weight"),
    (_level(weight=-1.0), "positive weight"),
    (_level(name="table"), "own terms"),
    (_level(make=inequality), "a cost"),
    (_level(times=[60]), "cannot be planned"),
    (_level(weight=1e12), "dwarfs every other"),
    (_level(weight=np.inf), "dwarfs every other"),
])
def test_level_tool_malformed(term, words):
    fb = check_level_tool(term)
    assert not fb.solved and words in fb.message


@pytest.fixture(scope="module")
def shortest():
    """The shortest period on the millisecond grid within every rating, found by brute
    force over the grid (the check only looks at the answer and one step below it)."""
    from acmpc_lib.studies.wipe import plan_wipe, torque_use

    planned = plan_wipe()
    grid = np.arange(2, 201) * PERIOD_STEP
    fits = [torque_use(planned, t).max() <= 1.0 for t in grid]
    first = int(np.argmax(fits))
    assert fits[first] and all(fits[first:]) and not any(fits[:first])  # monotone in tau
    return float(grid[first])


def test_wipe_period_correct_and_near_misses(shortest):
    assert check_wipe_period(shortest).solved
    longer = check_wipe_period(shortest + PERIOD_STEP)
    assert not longer.solved and "shorter does too" in longer.message
    short = check_wipe_period(shortest - PERIOD_STEP)
    assert not short.solved and "of its rating" in short.message


@pytest.mark.parametrize("tau, words", [(0.5, "no answer"), (0.001, "no motor"),
                                        ("0.014", "string"), (0.0, "out of range"),
                                        (np.nan, "not a finite")])
def test_wipe_period_absurd_and_malformed(tau, words):
    fb = check_wipe_period(tau)
    assert not fb.solved and words in fb.message
