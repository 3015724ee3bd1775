"""Argument checks shared by every ``acmpc`` subcommand (issue 17.1).

Every option is checked for type, finiteness, range and a resource cap *while parsing*,
before any work starts: the ``type=`` functions below raise
:class:`argparse.ArgumentTypeError`, which the CLI prints as one line and exit code 2.
Checks that involve several options (a horizon against the task's ``T``, the number of RK4
steps of a simulation) are plain functions raising
:class:`~acmpc_lib.errors.ProblemDefinitionError`, called from each subcommand's
``validate(args)`` hook (also before any work).

Every cap is stated with its reason in the message, e.g.::

    acmpc: error: argument --T: T 1000000000 is above the cap 10000 (T = 10000 takes ~8 s
    and ~170 MB; the cost of the solve grows with T)
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from acmpc_lib.errors import ProblemDefinitionError

# --------------------------------------------------------------------------- caps and ranges
#: (lo, hi) of a control period / time step [s] and why
TAU_RANGE = (1e-4, 0.1)
TAU_REASON = ("control periods between 0.1 ms and 100 ms; the thesis uses 0.01 s, and the "
              "arm's dynamics and the stiff table need steps of a few ms at most")
#: joint angles [rad]: beyond this the angle is only a lost multiple of 2 pi
Q_MAX = 100.0
Q_REASON = "about 16 turns; an angle beyond it only loses precision, use it modulo 2 pi"
#: heights / positions [m]: the arm reaches l1 + l2 = 1 m
HEIGHT_MAX = 10.0
HEIGHT_REASON = "ten times the arm's reach l1 + l2 = 1 m"
#: seeds: the range every NumPy generator accepts, so a run can be repeated anywhere
SEED_MAX = 2**32 - 1
#: closed-loop seeds per scenario run
SEEDS_MAX = 200
SEEDS_REASON = ("each seed is a full closed-loop run of every controller, ~0.5 s each: 200 "
                "seeds of scenario 3's five controllers take ~8 min")
#: tube weight rho: beyond it the tube term swamps the unit-scale cost in double precision
RHO_MAX = 1e6
RHO_REASON = "a larger tube weight swamps the task's unit-scale cost in double precision"
#: pull-to-table weight xi of the sliding task
XI_MAX = 1e3
XI_REASON = "beyond it the pull-to-table term outweighs the accelerations by > 1e5"
XI_WHAT = "xi (the pull_to_table weight)"
#: repeats of a timed figure
REPEATS_MAX = 100
REPEATS_REASON = "each repeat redoes the whole timed work; 100 repeats already take minutes"


#: ``--backend`` of ``acmpc scenario`` and ``acmpc shoot``: the ACMPC step's QP path -> the
#: :class:`~acmpc_lib.mpc.MPCConfig` fields (``clarabel``: the QP straight to Clarabel;
#: ``cvxpy``: the same QP as a cvxpy problem, the teaching path; ``daqp``: the active-set
#: DAQP workspace, the fast path)
BACKEND_CHOICES: dict[str, dict[str, str | None]] = {
    "clarabel": {"backend": "clarabel", "solver": None},
    "cvxpy": {"backend": "cvxpy", "solver": None},
    "daqp": {"backend": "qpsolvers", "solver": "daqp"},
}


def robot_type(text: str) -> str:
    """``type=`` for ``--robot``: a robot name or the path of an existing ``.urdf`` file
    (:func:`acmpc_lib.arm.robots.check_robot_spec`; the file itself is read by the
    subcommand's ``validate``, so a broken URDF is also rejected before any work)."""
    from acmpc_lib.arm.robots import check_robot_spec

    try:
        return check_robot_spec(text)
    except ProblemDefinitionError as exc:
        raise argparse.ArgumentTypeError(f"{exc.bare_message} {exc.hint}") from None


def _fmt(x: float) -> str:
    return f"{x:g}"


def _reason(reason: str) -> str:
    return f" ({reason})" if reason else ""


def integer(lo: int | None = None, hi: int | None = None, *, what: str = "the value",
            reason: str = "", hi_reason: str = "") -> Callable[[str], int]:
    """``type=`` for an integer in ``[lo, hi]``; ``hi`` is a resource cap, ``hi_reason``
    says why. Rejects ``1.7``, ``nan``, ``inf``, ``''`` and words."""

    def parse(text: str) -> int:
        try:
            value = int(text.strip(), 10)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{what} must be an integer, got {text!r}") from None
        if lo is not None and value < lo:
            raise argparse.ArgumentTypeError(f"{what} must be >= {lo}, got {value}"
                                             f"{_reason(reason)}")
        if hi is not None and value > hi:
            raise argparse.ArgumentTypeError(f"{what} {value} is above the cap {hi}"
                                             f"{_reason(hi_reason or reason)}")
        return value

    parse.__name__ = "integer"
    return parse


def positive_int(cap: int | None = None, *, reason: str = "", lo: int = 1,
                 what: str = "the value") -> Callable[[str], int]:
    """``type=`` for an integer ``lo <= n <= cap`` (``cap``: a resource cap with ``reason``)."""
    return integer(lo, cap, what=what, hi_reason=reason)


def finite_float(lo: float | None = None, hi: float | None = None, *,
                 lo_open: bool = False, what: str = "the value", reason: str = "",
                 lo_reason: str = "") -> Callable[[str], float]:
    """``type=`` for a finite float in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``);
    ``reason`` explains the cap ``hi``, ``lo_reason`` the lower bound."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{what} must be a finite number, got {text!r}")
        if lo is not None and (value <= lo if lo_open else value < lo):
            rel = ">" if lo_open else ">="
            raise argparse.ArgumentTypeError(
                f"{what} must be {rel} {_fmt(lo)}, got {_fmt(value)}{_reason(lo_reason)}")
        if hi is not None and value > hi:
            raise argparse.ArgumentTypeError(
                f"{what} {_fmt(value)} is above the cap {_fmt(hi)}{_reason(reason)}")
        return value

    parse.__name__ = "number"
    return parse


def bounded_float(bound: float, reason: str = "", *, what: str = "the value"
                  ) -> Callable[[str], float]:
    """``type=`` for a finite float with ``|x| <= bound``."""

    def parse(text: str) -> float:
        value = finite_float(what=what)(text)
        if abs(value) > bound:
            raise argparse.ArgumentTypeError(
                f"{what} {_fmt(value)} is beyond the bound +-{_fmt(bound)}{_reason(reason)}")
        return value

    parse.__name__ = "number"
    return parse


def tau_type() -> Callable[[str], float]:
    """``type=`` for a control period [s] in :data:`TAU_RANGE`."""
    return finite_float(TAU_RANGE[0], TAU_RANGE[1], what="tau", reason=TAU_REASON,
                        lo_reason=TAU_REASON)


def xi_type() -> Callable[[str], float]:
    """``type=`` for the pull-to-table weight ``xi`` of the sliding task."""
    return finite_float(0.0, XI_MAX, what=XI_WHAT, reason=XI_REASON,
                        lo_reason="0 switches the term off; a negative weight would reward "
                        "leaving the table")


def horizon_type() -> Callable[[str], int]:
    """``type=`` for an MPC horizon ``H >= 1`` (checked against ``T`` by
    :func:`check_horizons`)."""
    return positive_int(what="the horizon")


def nonempty(text: str) -> str:
    """``type=`` for a non-empty word."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty value is not allowed")
    return text.strip()


def csv_list(item: Callable[[str], int], *, what: str = "value"
             ) -> Callable[[str], list[int]]:
    """``type=`` for a comma-separated non-empty list, each item checked by ``item``;
    empty items (``1,,2``, ``,``) are rejected."""

    def parse(text: str) -> list:
        parts = [p.strip() for p in text.split(",")]
        if not text.strip() or any(not p for p in parts):
            raise argparse.ArgumentTypeError(
                f"{text!r} must be a comma-separated list of {what}s without empty items")
        return [item(p) for p in parts]

    parse.__name__ = "list"
    return parse


def csv_words(text: str) -> list[str]:
    """``type=`` for a comma-separated non-empty list of words (no empty items)."""
    parts = [p.strip() for p in text.split(",")]
    if not text.strip() or any(not p for p in parts):
        raise argparse.ArgumentTypeError(
            f"{text!r} must be a comma-separated list of names without empty items")
    return parts


# --------------------------------------------------------------------------- cross checks
def check_horizons(horizons: int | Sequence[int], T: int, option: str = "--H") -> None:
    """Every horizon must satisfy ``1 <= H <= T``, each listed once: the same rule (and
    message) in every subcommand; nothing is clipped or repeated silently."""
    hs = [horizons] if isinstance(horizons, int) else list(horizons)
    twice = sorted({int(H) for H in hs if hs.count(H) > 1})
    if twice:  # a repeated horizon would run again (or be merged) without a word
        raise ProblemDefinitionError(
            f"{option} lists the horizon(s) {twice} more than once.", term="H",
            hint="list every horizon once (so at most T of them).")
    for H in hs:
        if int(H) < 1:
            raise ProblemDefinitionError(f"{option} {H}: the horizon must be >= 1.", term="H",
                                         hint="H = 1 is the approximate constrained LQR.")
        if int(H) > T:
            raise ProblemDefinitionError(
                f"{option} {H}: the horizon is longer than the task (T = {T} steps) and "
                "cannot look past its end; it is not clipped.", term="H",
                hint=f"use a horizon between 1 and {T} (H = T is complete replanning).")


def check_writable_dir(path: str, option: str = "--out") -> Path:
    """Create ``path`` (and parents) if needed and prove a file can be written there, before
    any work starts; raise :class:`ProblemDefinitionError` otherwise."""
    if not str(path).strip():
        raise ProblemDefinitionError(f"{option} is empty.", term=option,
                                     hint="give a folder, e.g. --out figures")
    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".acmpc_write_test"):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise ProblemDefinitionError(f"{option} {path}: cannot write there ({reason}).",
                                     term=option, hint="choose a writable folder.") from None
    return folder


def check_existing_dir(path: str, option: str) -> Path:
    """``path`` must be an existing folder."""
    folder = Path(path)
    if not str(path).strip() or not folder.is_dir():
        raise ProblemDefinitionError(f"{option} {path!r} is not an existing folder.",
                                     term=option, hint="run from the repository root or "
                                     "pass an existing folder.")
    return folder


def cpu_cap() -> int:
    """The cap of ``--jobs``: the number of CPUs of this machine."""
    return os.cpu_count() or 1
