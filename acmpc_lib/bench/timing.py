"""Timing as the median of repeats (benchmarks and chapter 10; tests never assert times).

Two clocks: ``"wall"`` (``time.perf_counter``, what a control period sees) and ``"cpu"``
(``time.thread_time``, the CPU time of the calling thread). On a machine whose cores are shared
with other programs a wall time also holds the waits for a core (a solve of a few ms is often
preempted once, which can double it); the CPU time does not, so comparisons of two
computations measured on a busy machine use it. The thread's clock, not the process's: the
solvers run in the calling thread (one thread per numerical library in the course's kernels,
:data:`acmpc_lib.course.execute.ONE_THREAD`), idle or spinning threads of other libraries do
not count, and under a CPU-time limit (``RLIMIT_CPU``, as in the grader's sandbox) Linux
updates the process's clock only once per scheduler tick (a few ms), the thread's still to the
nanosecond.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

from acmpc_lib.errors import ProblemDefinitionError


@dataclass(frozen=True)
class Timing:
    """Repeated measurements of one call.

    Attributes
    ----------
    samples_s: time of every repeat [s] on ``clock`` (warm-up runs excluded).
    result: the return value of the last repeat.
    clock: ``"wall"`` or ``"cpu"`` (see the module's docstring).
    """

    samples_s: tuple[float, ...]
    result: Any
    clock: Literal["wall", "cpu"] = "wall"

    @property
    def median_s(self) -> float:
        """Median time [s]."""
        return float(statistics.median(self.samples_s))

    @property
    def median_ms(self) -> float:
        """Median time [ms]."""
        return 1e3 * self.median_s

    @property
    def min_s(self) -> float:
        """Fastest repeat [s]."""
        return float(min(self.samples_s))


_CLOCKS = {"wall": time.perf_counter, "cpu": time.thread_time}


def measure(fn: Callable[[], Any], *, repeats: int = 5, warmup: int = 1,
            clock: Literal["wall", "cpu"] = "wall") -> Timing:
    """Call ``fn()`` ``warmup`` times untimed, then ``repeats`` times timed on ``clock``.

    ``"wall"``: ``time.perf_counter``; ``"cpu"``: ``time.thread_time`` (see the module's
    docstring). The median is robust to the odd slow run; only the CPU clock is robust to a
    machine that is busy throughout.
    """
    if repeats < 1 or warmup < 0:
        raise ProblemDefinitionError(
            f"need repeats >= 1 and warmup >= 0, got repeats={repeats}, warmup={warmup}.",
            hint="use e.g. repeats=5, warmup=1.")
    if clock not in _CLOCKS:
        raise ProblemDefinitionError(
            f"unknown clock {clock!r}.", hint=f"use one of {sorted(_CLOCKS)}.")
    now = _CLOCKS[clock]
    result = None
    for _ in range(warmup):
        result = fn()
    samples = []
    for _ in range(repeats):
        t0 = now()
        result = fn()
        samples.append(now() - t0)
    return Timing(tuple(samples), result, clock)


def ratio(value: float | None, reference: float | None) -> float | None:
    """``value / reference``, or ``None`` when either is missing or the reference is 0."""
    if value is None or reference is None or reference <= 0:
        return None
    return float(value) / float(reference)
