"""Wall-clock timing as the median of repeats (benchmarks only; tests never assert times)."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from acmpc_lib.errors import ProblemDefinitionError


@dataclass(frozen=True)
class Timing:
    """Repeated measurements of one call.

    Attributes
    ----------
    samples_s: wall time of every repeat [s] (warm-up runs excluded).
    result: the return value of the last repeat.
    """

    samples_s: tuple[float, ...]
    result: Any

    @property
    def median_s(self) -> float:
        """Median wall time [s]."""
        return float(statistics.median(self.samples_s))

    @property
    def median_ms(self) -> float:
        """Median wall time [ms]."""
        return 1e3 * self.median_s

    @property
    def min_s(self) -> float:
        """Fastest repeat [s]."""
        return float(min(self.samples_s))


def measure(fn: Callable[[], Any], *, repeats: int = 5, warmup: int = 1) -> Timing:
    """Call ``fn()`` ``warmup`` times untimed, then ``repeats`` times timed.

    ``time.perf_counter`` wall time; the median is robust to the odd slow run on a busy
    2-core machine.
    """
    if repeats < 1 or warmup < 0:
        raise ProblemDefinitionError(
            f"need repeats >= 1 and warmup >= 0, got repeats={repeats}, warmup={warmup}.",
            hint="use e.g. repeats=5, warmup=1.")
    result = None
    for _ in range(warmup):
        result = fn()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        samples.append(time.perf_counter() - t0)
    return Timing(tuple(samples), result)


def ratio(value: float | None, reference: float | None) -> float | None:
    """``value / reference``, or ``None`` when either is missing or the reference is 0."""
    if value is None or reference is None or reference <= 0:
        return None
    return float(value) / float(reference)
