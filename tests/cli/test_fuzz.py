"""Fuzz every CLI option (issue 17.1), driven by the data in ``fuzz_cases.py``.

Each case must either be rejected cleanly (exit 2, exactly one stderr line, no traceback)
or, for a valid value, exit 0 with exactly one JSON object whose numbers are finite and
where every ``null`` has its ``<name>_reason`` beside it (the base run of a subcommand that
has no valid case is checked the same way). Cases run in process through
``acmpc_lib.cli.main``; a hang is caught by the suite's per-test timeout (pytest-timeout),
not by timing the case. A few run
as real subprocesses, killed at a deadline. Valid values of ``figures`` (a notebook kernel
per case) are checked up to the end of argument validation in process, and once for real in
a subprocess.
"""

from __future__ import annotations

import io
import os
import sys
import time
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

from acmpc_lib.cli import build_parser, main
from tests.cli import fuzz_cases
from tests.cli.fuzz_runner import classify, run_one

LIMIT_S = 60.0  # deadline of a subprocess case (killed after it): a hang, not a speed limit
ROOT = Path(__file__).resolve().parents[2]
CASES = fuzz_cases.cases()
# valid cases whose work is a kernel start: validated in process, run once as a subprocess
VALIDATE_ONLY = {"figures"}


def run_in_process(argv: list[str]) -> tuple[int | None, str, str, float]:
    """``main(argv)`` with stdout/stderr captured; a raised exception becomes a
    traceback-like stderr (so the classifier counts it as one)."""
    out, err = io.StringIO(), io.StringIO()
    start = time.perf_counter()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else 1
        except BaseException as exc:  # noqa: BLE001 - the test must see it, not crash
            err.write(f"Traceback (most recent call last):\n{type(exc).__name__}: {exc}\n")
            rc = 1
    return rc, out.getvalue(), err.getvalue(), time.perf_counter() - start


def _validate_only(argv: list[str], parser=None) -> tuple[int, str]:
    """Parse and run the subcommand's ``validate`` hook; (exit code, stderr). ``parser``:
    the CLI's parser, built here if not given (about 5 ms each; parsing does not change it,
    so a caller checking hundreds of cases builds it once)."""
    err = io.StringIO()
    with redirect_stderr(err):
        try:
            args = (parser or build_parser()).parse_args(argv)
            hook = getattr(args._module, "validate", None)
            if hook is not None:
                hook(args)
        except SystemExit as exc:
            return int(exc.code), err.getvalue()
        except Exception as exc:  # noqa: BLE001
            return 2, f"{type(exc).__name__}: {exc}\n"
    return 0, ""


# subcommands whose JSON no valid case below shows (every case of theirs is a bad value, or
# may fail): their base run is checked on its own; ``figures`` runs for real in
# test_fuzz_subprocess
ONLY_IN_BASE_RUN = sorted({c.cmd for c in CASES} - {c.cmd for c in CASES if c.ok is True}
                          - VALIDATE_ONLY)


@pytest.mark.parametrize("cmd", ONLY_IN_BASE_RUN)
def test_base_run_explains_every_null(cmd: str) -> None:
    """The base run of a subcommand without a valid case: one JSON object, every ``null``
    with its reason."""
    fuzz_cases.ensure_tiny_notebooks()
    argv = fuzz_cases.baselines()[cmd]
    rc, out, err, _ = run_in_process(argv)
    category, detail = classify(rc, out, err, True)
    assert category == "ok", f"{argv}: {category}: {detail}"


@pytest.fixture(autouse=True)
def _quick_scheduler_deadline(monkeypatch):
    """A scheduler that never answers is given 0.2 s instead of the CLI's 3 s: the same
    one-line error, sooner (the cases run in this process, so the module constant is it)."""
    import acmpc_lib.cli.scenario as scenario_cli

    monkeypatch.setattr(scenario_cli, "SCHEDULER_TIMEOUT_S", 0.2)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_fuzz_case(case: fuzz_cases.Case) -> None:
    fuzz_cases.ensure_tiny_notebooks()
    if case.cmd in VALIDATE_ONLY and case.ok is not False:
        rc, err = _validate_only(case.argv)
        if case.ok:
            assert rc == 0, f"{case.argv}: a valid value was rejected: {err}"
        else:
            assert rc in (0, 2) and "Traceback" not in err
        return
    rc, out, err, _ = run_in_process(case.argv)
    category, detail = classify(rc, out, err, case.ok)
    if case.cmd == "handout":  # never deletes what it did not write, whatever it exits with
        gone = fuzz_cases.victim_intact()
        fuzz_cases.ensure_tiny_notebooks()
        assert not gone, f"{case.argv} deleted {gone}"
    if case.ok is True:
        assert category == "ok", f"{case.argv}: {category}: {detail}"
    elif case.ok is False:
        assert category == "clean", f"{case.argv}: {category}: {detail}"
    else:
        assert category in ("clean", "ok"), f"{case.argv}: {category}: {detail}"


def test_most_rejections_happen_at_validation() -> None:
    """The enumeration is mostly bad values, and they are caught before any work."""
    bad = [c for c in CASES if c.ok is False]
    assert len(bad) > 0.7 * len(CASES)
    parser = build_parser()
    rejected = sum(_validate_only(c.argv, parser)[0] == 2 for c in bad)
    assert rejected >= 0.95 * len(bad), f"only {rejected} of {len(bad)} fail at validation"


def test_a_resource_cap_says_what_the_cap_is_and_why() -> None:
    """Every rejected huge value names the cap (or bound, or the task's T) with a reason."""
    huge = [c for c in CASES if c.id.split("=")[-1].startswith("huge") and c.ok is False
            and "--controllers" not in c.argv]  # a name list: "1000000000" is just unknown
    assert len(huge) >= 20
    for case in huge:
        rc, _, err, _ = run_in_process(case.argv)
        assert rc == 2, case.argv
        assert ("cap" in err or "bound" in err or "longer than the task" in err) and "(" in err, \
            f"{case.argv}: {err}"


SUBPROCESS_CASES = [
    (["oned", "--T", "1.7", "--json"], 2),                       # argparse type check
    (["simulate", "--duration", "0.015", "--json"], 2),          # cross-option check
    (["model", "--q", "0.3", "0.2", "--json"], 0),               # a valid run
    (["plan", "--robot", fuzz_cases.BROKEN_URDF, "--json"], 2),  # urdfdom's C++ stderr
    (["figures", "--notebooks", fuzz_cases.TINY_NOTEBOOKS, "--only", "00", "--out",
      fuzz_cases.FIGURES_OUT, "--json"], 0),                     # a kernel, for real
]


@pytest.mark.parametrize("argv,code", SUBPROCESS_CASES, ids=[a[0] + "-" + a[1] for a, _ in
                                                              SUBPROCESS_CASES])
def test_fuzz_subprocess(argv: list[str], code: int) -> None:
    """The real process: exit code, one stderr line, no traceback, one JSON object."""
    fuzz_cases.ensure_tiny_notebooks()
    rc, out, err, _ = run_one(argv, str(ROOT), LIMIT_S)
    category, detail = classify(rc, out, err, code == 0)
    assert rc == code, f"{argv}: rc={rc} {err}"
    assert category == ("ok" if code == 0 else "clean"), detail
    if argv[0] == "figures":
        assert os.path.isdir(fuzz_cases.FIGURES_OUT)


def test_enumeration_is_data() -> None:
    """Every option of every subcommand is fuzzed (adding an option = adding a line)."""
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    fuzzed = {(o.cmd, o.option) for o in fuzz_cases.OPTIONS}
    missing = []
    for name, p in sub.choices.items():
        for action in p._actions:
            if action.dest in ("help", "json") or action.nargs == 0:
                continue  # flags take no value
            opt = action.option_strings[0] if action.option_strings else None
            if (name, opt) not in fuzzed:
                missing.append(f"{name} {opt or action.dest}")
    assert not missing, f"options without a fuzz line in fuzz_cases.py: {missing}"
    assert sys.executable


def test_a_non_finite_result_is_an_error_not_a_silent_null() -> None:
    import numpy as np

    from acmpc_lib.cli import to_jsonable
    from acmpc_lib.errors import ACMPCError

    assert to_jsonable({"a": [np.float64(1.5), 2], "b": None}) == {"a": [1.5, 2], "b": None}
    for bad in (float("nan"), np.inf, np.array([0.0, -np.inf])):
        with pytest.raises(ACMPCError, match="non-finite number .* at 'r.x"):
            to_jsonable({"r": {"x": bad}})


def test_the_null_check_names_every_unexplained_null() -> None:
    from tests.cli.fuzz_runner import null_paths

    ok = {"a": None, "a_reason": "why", "b": 1, "b_reason": None,
          "l": [1, None], "l_reason": "why", "d": {"x": [2]},
          "eta_c": {"mean": None, "std": None}, "eta_c_reason": "every seed: t_b = 0"}
    assert null_paths(ok) == set()
    bad = {"mu": None, "nu": None, "nu_reason": "why", "d": {"x": None}, "l": [None],
           "t_reason": None, "s": 1, "s_reason": 3, "e": {"mean": None}, "e_reason": None}
    assert null_paths(bad) == {".mu", ".d.x", ".l[]", ".t_reason", ".s_reason (not a string)",
                               ".e.mean"}
