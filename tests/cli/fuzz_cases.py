"""The CLI fuzz enumeration, as data (issue 17.1).

One :class:`Opt` line per subcommand option. Each line is expanded into one case per value
class of its kind (negative, zero, huge, NaN, inf, non-number, wrong count, empty, ...);
``ok`` names the classes that are valid input (the command must then exit 0 with one JSON
object of finite numbers), every other class must be rejected (exit 2, one stderr line, no
traceback, within 10 s). ``extra`` adds hand-picked values: ``{name: (argv_tail, ok)}``,
``ok`` being ``True``, ``False`` or ``None`` (either outcome is fine, e.g. a table that may or
may not make the plan infeasible).

Adding an option to the CLI = adding one line to :data:`OPTIONS`. Used by
``tests/cli/test_fuzz.py`` (in process) and ``tests/cli/fuzz_runner.py`` (subprocesses,
the before/after counts).
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

# a folder with one trivial chapter-like notebook, so `figures` cases start a kernel only
# (written by ensure_tiny_notebooks(); outside the repository so nbval does not collect it)
TINY_NOTEBOOKS = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_notebooks")
FIGURES_OUT = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_figures")
# a course folder (``notebooks/00_tiny.ipynb``) for the teacher's commands, and their outputs
TINY_COURSE = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_course")
HANDOUT_OUT = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_handout")
GRADE_OUT = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_grade" / "gradebook.csv")
NOT_A_NOTEBOOK = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_submission.ipynb")
BOOK_OUT = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_book")


def ensure_tiny_notebooks() -> str:
    """Write ``TINY_NOTEBOOKS/00_tiny.ipynb`` (one code cell) if missing; return the folder."""
    folder = Path(TINY_NOTEBOOKS)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "00_tiny.ipynb"
    if not path.exists():
        nb = {"cells": [{"cell_type": "code", "execution_count": None, "id": "c0",
                         "metadata": {}, "outputs": [], "source": "x = 1 + 1"}],
              "metadata": {"kernelspec": {"name": "python3", "display_name": "Python 3",
                                          "language": "python"}},
              "nbformat": 4, "nbformat_minor": 5}
        path.write_text(json.dumps(nb))
    course = Path(TINY_COURSE) / "notebooks"
    course.mkdir(parents=True, exist_ok=True)
    (course / "00_tiny.ipynb").write_text(path.read_text())
    Path(NOT_A_NOTEBOOK).write_text("this is not a notebook")
    return str(folder)

# value classes per kind: {class name: argv tail for the option}
INT = {"neg": ["-1"], "zero": ["0"], "huge": ["1000000000"], "nan": ["nan"], "inf": ["inf"],
       "nonnum": ["abc"], "fraction": ["1.7"], "empty": [""]}
FLOAT = {"neg": ["-1"], "zero": ["0"], "huge": ["1e300"], "tiny": ["1e-9"], "nan": ["nan"],
         "inf": ["inf"], "-inf": ["-inf"], "nonnum": ["abc"], "empty": [""]}
PAIR = {"neg": ["-1", "-1"], "zero": ["0", "0"], "huge": ["1e9", "0"], "nan": ["nan", "nan"],
        "inf": ["inf", "0"], "nan2": ["0", "nan"], "nonnum": ["a", "b"], "one": ["1"],
        "three": ["1", "2", "3"], "none": []}
INTLIST = {"neg": ["-1"], "zero": ["0"], "huge": ["1000000000"], "nan": ["nan"],
           "inf": ["inf"], "nonnum": ["abc"], "fraction": ["1.5"], "none": [],
           "empty": [""]}
CSV_INT = {"neg": ["-1"], "zero": ["0"], "huge": ["1000000000"], "nan": ["nan"],
           "nonnum": ["abc"], "comma": [","], "gap": ["1,,2"], "empty": [""]}
CHOICE = {"bogus": ["bogus"], "empty": [""], "none": []}
PATH = {"empty": [""], "impossible": ["/proc/acmpc_no_such/x"], "under_file": ["/dev/null/x"],
        "none": []}


@dataclass(frozen=True)
class Opt:
    """One option to fuzz: ``acmpc CMD BASE... OPTION VALUE... --json``."""

    cmd: str
    option: str | None          # None: a positional argument
    kind: dict[str, list[str]]
    ok: frozenset[str] = frozenset()
    extra: dict[str, tuple[list[str], bool | None]] = field(default_factory=dict)
    base: tuple[str, ...] | None = None   # overrides BASE[cmd]


def opt(cmd, option, kind, ok=(), extra=None, base=None) -> Opt:
    return Opt(cmd, option, kind, frozenset(ok), dict(extra or {}), base)


# small, fast base arguments per subcommand (a fuzzed option replaces the same option here)
BASE: dict[str, tuple[str, ...]] = {
    "oned": ("--T", "20"),
    "model": (),
    "simulate": ("--duration", "0.1"),
    "plan": (),
    "shoot": ("--H", "1", "2"),
    "scenario": ("1",),
    "bench": ("--only", "step", "--horizons", "1", "--no-peers"),
    "figures": ("--notebooks", TINY_NOTEBOOKS, "--only", "00", "--out", FIGURES_OUT),
    "handout": ("--course", TINY_COURSE, "--out", HANDOUT_OUT, "--force"),
    "grade": (NOT_A_NOTEBOOK, "--course", TINY_COURSE, "--out", GRADE_OUT),
    "book": ("--course", TINY_COURSE, "--only", "00", "--out", BOOK_OUT),
}

OPTIONS: list[Opt] = [
    # ---- oned
    opt("oned", "--T", INT, extra={"small": (["3"], True), "two": (["2"], None)}),
    opt("oned", "--k", CHOICE | {"four": ["4"]}),
    opt("oned", "--method", CHOICE),
    opt("oned", "--target", FLOAT, ok={"neg", "zero", "tiny"}),
    opt("oned", "--tol", FLOAT, ok={"tiny"}),
    opt("oned", "--cost-to-go", CHOICE),
    opt("oned", "--H", INT, extra={"T": (["20"], True), "over_T": (["21"], False)}),
    opt("oned", "--nu", FLOAT, ok={"tiny"}, extra={"ten": (["10"], True)}),
    # ---- model
    opt("model", "--q", PAIR, ok={"neg", "zero"}),
    opt("model", "--dq", PAIR, ok={"neg", "zero"}),
    # ---- simulate
    opt("simulate", "--q", PAIR, ok={"neg", "zero"}),
    opt("simulate", "--dq", PAIR, ok={"neg", "zero"}),
    opt("simulate", "--duration", FLOAT,
        extra={"off_grid": (["0.015"], False), "long": (["1000000"], False)}),
    opt("simulate", "--table", FLOAT, ok={"neg"}, extra={"zero": (["0"], None)}),
    opt("simulate", "--tau", FLOAT, extra={"coarse": (["0.02"], True)}),
    opt("simulate", "--substeps", INT, extra={"one": (["1"], True)}),
    # ---- plan
    opt("plan", "--xi", FLOAT, ok={"zero", "tiny"}),
    opt("plan", "--T", INT, extra={"large": (["1000"], False), "small": (["20"], True)}),
    opt("plan", "--tau", FLOAT, extra={"coarse": (["0.02"], True)}),
    opt("plan", "--table-height", FLOAT, ok={"neg"}, extra={"zero": (["0"], None)}),
    opt("plan", "--method", CHOICE),
    # ---- shoot
    opt("shoot", "--xi", FLOAT, ok={"zero", "tiny"}),
    opt("shoot", "--rho", FLOAT, ok={"zero", "tiny"}),
    opt("shoot", "--H", INTLIST, extra={"T": (["50"], True), "over_T": (["51"], False)}),
    opt("shoot", "--backend", CHOICE),
    opt("shoot", "--solver", CHOICE),
    opt("shoot", "--cost-to-go", CHOICE),
    opt("shoot", "--linearization", CHOICE),
    opt("shoot", "--start", PAIR, ok={"neg", "zero"}, extra={"near": (["1.5", "0"], None)}),
    # ---- scenario
    opt("scenario", None, CHOICE | {"five": ["5"], "zero": ["0"], "neg": ["-1"]}, base=()),
    opt("scenario", "--seed", INT, ok={"zero", "huge"},
        extra={"too_big": (["100000000000000000000"], False)}),
    opt("scenario", "--seeds", INT, extra={"two": (["2"], True)}),
    opt("scenario", "--H", INTLIST, extra={"T": (["50"], True), "over_T": (["51"], False),
                                           "two": (["5", "10"], False)}),
    opt("scenario", "--H", INTLIST, base=("2",),
        extra={"over_T": (["1", "51"], False)}),
    opt("scenario", "--table-offset", FLOAT, ok={"neg", "zero", "tiny"}),
    opt("scenario", "--rho", FLOAT, ok={"zero", "tiny"}),
    opt("scenario", "--tolerance", FLOAT, ok={"tiny"}),
    opt("scenario", "--space", CHOICE),
    opt("scenario", "--controllers", CSV_INT, extra={"known": (["acmpc"], True),
                                                     "unknown": (["pid"], False)}),
    opt("scenario", "--noise-sigma", FLOAT, ok={"zero", "tiny"}),
    opt("scenario", "--pid-omega", FLOAT, ok={"tiny"}),
    opt("scenario", "--scheduler", {"bogus": ["abc"], "empty": [""], "none": []}),
    opt("scenario", "--jobs", INT, extra={"one": (["1"], True)}),
    opt("scenario", "--jobs", INT, base=("3", "--seeds", "2", "--controllers", "pid")),
    # ---- bench
    opt("bench", "--only", CHOICE),
    opt("bench", "--repeats", INT, base=("--only", "ocp", "--no-peers"),
        extra={"one": (["1"], True)}),
    opt("bench", "--step-repeats", INT, extra={"one": (["1"], True)}),
    opt("bench", "--xi", FLOAT, ok={"zero", "tiny"}, base=("--only", "ocp", "--no-peers",
                                                          "--repeats", "1")),
    opt("bench", "--horizons", CSV_INT, extra={"two": (["1,2"], True),
                                               "over_T": (["51"], False)}),
    # ---- figures
    opt("figures", "--out", PATH),
    opt("figures", "--notebooks", PATH, base=("--only", "00", "--out", FIGURES_OUT)),
    opt("figures", "--only", CHOICE),
    opt("figures", "--timeout", INT, extra={"ten": (["60"], True)}),
    # ---- handout, grade, book (the teacher's side)
    opt("handout", "--out", PATH),
    opt("handout", "--course", PATH),
    opt("grade", None, {"none": []}, extra={"missing": (["/nonexistent/x.ipynb"], None)},
        base=("--course", TINY_COURSE, "--out", GRADE_OUT)),
    opt("grade", "--out", PATH),
    opt("grade", "--feedback", PATH),
    opt("grade", "--timeout", FLOAT, ok={"tiny"}),
    opt("grade", "--course", PATH),
    opt("grade", "--jobs", INT, extra={"one": (["1"], True)}),
    opt("grade", "--scheduler", {"bogus": ["not an address"], "empty": [""], "none": []}),
    opt("grade", "--sandbox", CHOICE, extra={"off": (["off"], True)}),
    opt("grade", "--memory-limit", INT),
    opt("grade", "--cpu-limit", INT),
    opt("grade", "--file-limit", INT),
    opt("grade", "--process-limit", INT),
    opt("book", "--out", PATH),
    opt("book", "--only", {"bogus": ["99"], "empty": [""]}),
    opt("book", "--timeout", FLOAT, extra={"tiny": (["1e-9"], None)}),
    opt("book", "--course", PATH),
]


@dataclass(frozen=True)
class Case:
    """One fuzz case: ``argv`` (without the program name) and the expected outcome."""

    id: str
    argv: list[str]
    ok: bool | None          # True: must succeed, False: must be rejected, None: either
    cmd: str


def _with_option(base: tuple[str, ...], option: str, values: list[str]) -> list[str]:
    """``base`` with ``option`` (and the values that followed it) replaced by ``values``."""
    out, i = [], 0
    while i < len(base):
        if base[i] == option:
            i += 1
            while i < len(base) and not base[i].startswith("--"):
                i += 1
            continue
        out.append(base[i])
        i += 1
    return out + [option, *values]


def cases() -> list[Case]:
    """Every fuzz case, in a stable order with unique ids."""
    out: list[Case] = []
    seen: set[str] = set()
    for o in OPTIONS:
        base = BASE[o.cmd] if o.base is None else o.base
        values = {k: (v, k in o.ok) for k, v in o.kind.items()}
        values.update(o.extra)
        for name, (tail, ok) in values.items():
            if o.option is None:
                argv = [o.cmd, *tail, *base, "--json"]
            else:
                argv = [o.cmd, *_with_option(base, o.option, tail), "--json"]
            cid = f"{o.cmd}{o.option or '<arg>'}={name}"
            k = 2
            while cid in seen:
                cid = f"{o.cmd}{o.option or '<arg>'}={name}#{k}"
                k += 1
            seen.add(cid)
            out.append(Case(cid, argv, ok, o.cmd))
    return out


def baselines() -> dict[str, list[str]]:
    """The base run of every subcommand (valid input; used to tell legit nulls apart)."""
    out = {}
    for cmd, base in BASE.items():
        if cmd == "scenario":
            base = ("1",)
        out[cmd] = [cmd, *base, "--json"]
    return out
