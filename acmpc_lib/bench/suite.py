"""Wall time of every notebook under ``pytest --nbval-lax`` (benchmark item 4).

One ``pytest`` run executes the notebooks exactly as CI does (the repository's
``pyproject.toml`` adds ``--nbval-lax``); its JUnit XML report gives the time of every cell,
summed here per notebook. The first cell's time includes starting the kernel, which a
student also waits for. The total wall time of the run (pytest start-up, collection and
kernel shut-downs included) is reported next to the sum.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from acmpc_lib.errors import ProblemDefinitionError


@dataclass
class NotebookTiming:
    """One notebook: summed cell times [s], number of cells run and failed."""

    path: str
    seconds: float
    cells: int
    failures: int


@dataclass
class SuiteTiming:
    """The whole run.

    Attributes
    ----------
    notebooks: one :class:`NotebookTiming` per notebook, in run order.
    wall_s: wall time of the ``pytest`` process [s].
    returncode: pytest's exit code (0 = every cell passed).
    command: the command that was run.
    """

    notebooks: list[NotebookTiming] = field(default_factory=list)
    wall_s: float = 0.0
    returncode: int = 0
    command: list[str] = field(default_factory=list)

    @property
    def total_cells_s(self) -> float:
        """Sum of all cell times [s]."""
        return float(sum(nb.seconds for nb in self.notebooks))

    def as_dict(self) -> dict[str, object]:
        return {"wall_s": self.wall_s, "cells_s": self.total_cells_s,
                "returncode": self.returncode,
                "notebooks": {nb.path: {"seconds": nb.seconds, "cells": nb.cells,
                                        "failures": nb.failures} for nb in self.notebooks}}


def find_notebooks(root: Path, pattern: str = "notebooks/**/*.ipynb") -> list[Path]:
    """Notebooks below ``root`` (checkpoints skipped), sorted, relative to ``root``."""
    found = sorted(p.relative_to(root) for p in root.glob(pattern)
                   if ".ipynb_checkpoints" not in p.parts)
    return found


def _notebook_of(testcase: ET.Element, notebooks: list[Path]) -> str | None:
    """Map a JUnit test case (classname ``notebooks.01_x.ipynb`` style) to its notebook."""
    classname = testcase.get("classname", "")
    for nb in notebooks:
        dotted = ".".join(nb.with_suffix("").parts)
        if classname == f"{dotted}.ipynb" or classname.startswith(dotted):
            return str(nb)
    return None


def parse_junit(xml_text: str, notebooks: list[Path]) -> list[NotebookTiming]:
    """Per-notebook sums of the cell times in a pytest JUnit XML report."""
    root = ET.fromstring(xml_text)
    sums: dict[str, NotebookTiming] = {}
    for case in root.iter("testcase"):
        nb = _notebook_of(case, notebooks)
        if nb is None:
            continue
        entry = sums.setdefault(nb, NotebookTiming(nb, 0.0, 0, 0))
        entry.seconds += float(case.get("time", 0.0))
        entry.cells += 1
        if case.find("failure") is not None or case.find("error") is not None:
            entry.failures += 1
    order = {str(nb): i for i, nb in enumerate(notebooks)}
    return sorted(sums.values(), key=lambda e: order.get(e.path, len(order)))


def time_notebooks(root: Path, notebooks: list[Path] | None = None, *,
                   timeout_s: float = 1800.0) -> SuiteTiming:
    """Run ``pytest`` on ``notebooks`` (default: all under ``root/notebooks``) in ``root``.

    ``MPLBACKEND=Agg`` should be set by the caller's environment as in CI.
    """
    root = Path(root).resolve()
    notebooks = find_notebooks(root) if notebooks is None else [Path(p) for p in notebooks]
    if not notebooks:
        raise ProblemDefinitionError(f"no notebooks found under {root / 'notebooks'}.",
                                     hint="run from the repository root or pass --root.")
    with tempfile.TemporaryDirectory(prefix="acmpc-suite-") as tmp:
        report = Path(tmp) / "junit.xml"
        cmd = [sys.executable, "-m", "pytest", "-q", "--nbval-lax", "-p", "no:cacheprovider",
               f"--junitxml={report}", *map(str, notebooks)]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True,
                              timeout=timeout_s, check=False)
        wall = time.perf_counter() - t0
        text = report.read_text() if report.exists() else "<testsuites/>"
    return SuiteTiming(parse_junit(text, notebooks), wall, proc.returncode, cmd)
