"""The grader's re-check runs in a child process with a deadline per exercise: a check that
runs too long is stopped at the deadline and graded ``error``, a child that dies fails only
the answer it died on, and the exercises after either are still graded (by a fresh child).

The checks are a synthetic course's own ``checks/*.py`` of a chapter ``99_slow`` (no library
module: the child imports nothing heavy), called directly (no notebook runs)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from acmpc_lib.course.chapters import Chapter
from acmpc_lib.course.grade import ERROR, NOT_YET, SOLVED, Rechecker

CHECKS = '''import os
import time

from acmpc_lib.exercises import correct, handover, not_yet


@handover
def check_sleep(seconds):
    time.sleep(seconds)
    return correct("99.1 sleep", f"slept {seconds} s.")


@handover
def check_exit(code):
    os._exit(code)


@handover
def check_answer(x):
    if x == 42:
        return correct("99.3 answer", "42 it is.")
    return not_yet("99.3 answer", f"{x} is not it.", "think of a famous number.")
'''


@pytest.fixture(scope="module")
def course(tmp_path_factory) -> tuple[Chapter, Path]:
    root = tmp_path_factory.mktemp("course")
    (root / "notebooks").mkdir()
    (root / "checks").mkdir()
    (root / "checks" / "slow_checks.py").write_text(CHECKS)
    return Chapter("99_slow", root / "notebooks" / "99_slow.ipynb", ()), root


def job(check: str, *args) -> tuple[str, dict]:
    """A hand-over payload as a kernel writes it (through JSON)."""
    return check, json.loads(json.dumps({"check": check, "args": list(args), "kwargs": {}}))


def test_a_slow_re_check_is_stopped_at_its_deadline(course):
    chapter, root = course
    t0 = time.perf_counter()
    with Rechecker(chapter, root, timeout_s=0.5) as rechecker:
        got = rechecker.verdicts([job("check_sleep", 30), job("check_answer", 42),
                                  job("check_answer", 7)], seed=None)
    took = time.perf_counter() - t0
    assert got[0][0] == ERROR and "deadline of 0.5 s" in got[0][1], got[0]
    assert [v for v, _ in got[1:]] == [SOLVED, NOT_YET], got
    assert "42 it is" in got[1][1]
    assert took < 10, f"the 30 s check was not stopped at its deadline ({took:.1f} s)"


def test_a_re_check_that_kills_its_process_fails_only_its_answer(course):
    chapter, root = course
    with Rechecker(chapter, root, timeout_s=20) as rechecker:
        got = rechecker.verdicts([job("check_answer", 42), job("check_exit", 3),
                                  job("check_answer", 42), job("check_sleep", 0)], seed=None)
    assert got[0][0] == SOLVED and got[2][0] == SOLVED and got[3][0] == SOLVED, got
    assert got[1][0] == ERROR and "died" in got[1][1] and "exit code 3" in got[1][1], got[1]


def test_a_check_the_course_does_not_define_is_an_error(course):
    chapter, root = course
    with Rechecker(chapter, root, timeout_s=20) as rechecker:
        (verdict, message), = rechecker.verdicts([job("check_missing", 1)], seed=None)
    assert verdict == ERROR and "defines no check_missing" in message
