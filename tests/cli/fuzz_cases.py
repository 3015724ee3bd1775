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
import socket
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path

# a folder with one trivial chapter-like notebook, so `figures` cases start a kernel only
# (written by ensure_tiny_notebooks(); outside the repository so nbval does not collect it)
TINY_NOTEBOOKS = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_notebooks")
FIGURES_OUT = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_figures")
# a course folder (``notebooks/00_tiny.ipynb``) for the teacher's commands, and their outputs
TINY_COURSE = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_course")
# (a new name: a hand-out written before its marker file existed cannot be replaced)
HANDOUT_OUT = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_handout_marked")
GRADE_OUT = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_grade" / "gradebook.csv")
NOT_A_NOTEBOOK = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_submission.ipynb")
BOOK_OUT = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_book")
# issue 25: a course a wrong --out must not touch (notebooks/, solutions/, data/), a folder
# with someone's files (not a hand-out), and a course without chapters
VICTIM_COURSE = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_victim_course")
UNRELATED_DIR = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_unrelated")
EMPTY_COURSE = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_empty_course")
EMPTY_COURSE_OUT = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_empty_course_out")

# issue 27: URDFs for `plan --robot` (a broken file, an arm of one joint that has no task),
# and the course's own two-link URDF (a valid path)
BROKEN_URDF = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_broken.urdf")
ONE_JOINT_URDF = str(Path(tempfile.gettempdir()) / "acmpc_fuzz_one_joint.urdf")
COURSE_URDF = str(Path(__file__).resolve().parents[2] / "data" / "robots" / "two_link.urdf")

_SILENT: list[str] = []


def silent_scheduler() -> str:
    """``127.0.0.1:PORT`` of a loopback listener (a daemon thread of this process) that
    accepts every connection and never answers: a scheduler that hangs the handshake."""
    if not _SILENT:
        srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        srv.bind(("127.0.0.1", 0))
        srv.listen(16)
        held: list[socket.socket] = []

        def serve() -> None:
            while True:
                conn, _ = srv.accept()
                held.append(conn)  # keep it open, say nothing

        threading.Thread(target=serve, daemon=True, name="silent-scheduler").start()
        _SILENT.append(f"127.0.0.1:{srv.getsockname()[1]}")
    return _SILENT[0]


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
    victim = Path(VICTIM_COURSE)
    for sub in ("notebooks/solutions", "data"):
        (victim / sub).mkdir(parents=True, exist_ok=True)
    (victim / "notebooks" / "00_tiny.ipynb").write_text(path.read_text())
    (victim / "notebooks" / "solutions" / "00_tiny_solutions.ipynb").write_text(
        path.read_text())
    (victim / "data" / "reference.json").write_text("{}")
    Path(UNRELATED_DIR).mkdir(parents=True, exist_ok=True)
    (Path(UNRELATED_DIR) / "thesis.tex").write_text("someone's work, not a hand-out")
    (Path(EMPTY_COURSE) / "notebooks").mkdir(parents=True, exist_ok=True)
    Path(BROKEN_URDF).write_text('<robot name="r"><link name="a"/><joint name="j" '
                                 'type="revolute"><parent link="a"/><child link="b"/>'
                                 "</joint></robot>")  # no limit, no child link
    Path(ONE_JOINT_URDF).write_text(
        '<robot name="pendulum"><link name="base"/><joint name="j" type="revolute">'
        '<parent link="base"/><child link="ee"/><axis xyz="0 -1 0"/>'
        '<limit lower="-3" upper="3" effort="10" velocity="1"/></joint><link name="ee">'
        '<inertial><origin xyz="0 0 -0.5"/><mass value="1"/><inertia ixx="0.01" ixy="0" '
        'ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link></robot>')
    return str(folder)


def victim_intact() -> list[str]:
    """The files of :data:`VICTIM_COURSE` and :data:`UNRELATED_DIR` that are gone."""
    want = [Path(VICTIM_COURSE) / "notebooks" / "00_tiny.ipynb",
            Path(VICTIM_COURSE) / "notebooks" / "solutions" / "00_tiny_solutions.ipynb",
            Path(VICTIM_COURSE) / "data" / "reference.json",
            Path(UNRELATED_DIR) / "thesis.tex"]
    return [str(p) for p in want if not p.is_file()]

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
    opt("plan", "--robot", CHOICE | {"missing": ["/proc/acmpc_no_such/arm.urdf"],
                                     "not_urdf": [NOT_A_NOTEBOOK], "broken": [BROKEN_URDF],
                                     "one_joint": [ONE_JOINT_URDF]},
        base=("--T", "20"), extra={"three": (["three-link-planar"], True),
                                   "urdf": ([COURSE_URDF], True)}),
    # one real run on the three-link arm (its multistart plan, ~1.5 s, is most of it)
    opt("scenario", "--robot", CHOICE | {"missing": ["/proc/acmpc_no_such/arm.urdf"],
                                         "broken": [BROKEN_URDF], "one_joint": [ONE_JOINT_URDF]},
        base=("1", "--controllers", "aclqr"), extra={"three": (["three-link-planar"], True)}),
    opt("scenario", "--robot", {}, base=("2",),
        extra={"scenario2_three": (["three-link-planar"], False)}),
    # scenario 3 on the UR5: the wipe's push and noise (chapter 12), one controller
    opt("scenario", "--robot", {}, base=("3", "--controllers", "aclqr"),
        extra={"scenario3_ur5": (["ur5"], True)}),
    opt("scenario", "--robot", {}, base=("1", "--controllers", "nmpc_h5"),
        extra={"nmpc_three": (["three-link-planar"], True)}),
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
    # (two seeds in this process: the process pool's start, ~3 s, is not this option's check;
    # tests/studies/test_sweep.py runs the CLI's seeds on joblib and on Dask)
    opt("scenario", "--seeds", INT, base=("1", "--jobs", "1"), extra={"two": (["2"], True)}),
    opt("scenario", "--H", INTLIST, extra={"T": (["50"], True), "over_T": (["51"], False),
                                           "two": (["5", "10"], False)}),
    opt("scenario", "--H", INTLIST, base=("2",),
        extra={"over_T": (["1", "51"], False)}),
    opt("scenario", "--table-offset", FLOAT, ok={"neg", "zero", "tiny"}),
    opt("scenario", "--rho", FLOAT, ok={"zero", "tiny"}),
    opt("scenario", "--tolerance", FLOAT, ok={"tiny"}),
    opt("scenario", "--space", CHOICE),
    opt("scenario", "--controllers", CSV_INT, extra={"known": (["acmpc"], True),
                                                     "named": (["pid"], True),
                                                     "unknown": (["pidd"], False)}),
    opt("scenario", "--noise-sigma", FLOAT, ok={"zero", "tiny"}),
    opt("scenario", "--pid-omega", FLOAT, base=("3", "--controllers", "pid"),
        extra={"tiny": (["1e-9"], None), "soft": (["15"], True)}),
    opt("scenario", "--seam", CHOICE),
    opt("scenario", "--backend", CHOICE),
    opt("scenario", "--seam-weight", FLOAT, ok={"zero", "tiny"}),
    opt("scenario", "--seam-weight", {}, base=("1", "--seam", "exact"),
        extra={"with_exact": (["0.8"], False)}),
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
    # (a real run on the three-link arm is tests/cli/test_bench.py's)
    opt("bench", "--robot", CHOICE | {"missing": ["/proc/acmpc_no_such/arm.urdf"],
                                      "broken": [BROKEN_URDF], "one_joint": [ONE_JOINT_URDF]}),
    # (one horizon: the NMPC step timing at every default horizon is the benchmarks' work)
    opt("bench", "--robot", {}, base=("--only", "nmpc", "--horizons", "1"),
        extra={"nmpc_three": (["three-link-planar"], True)}),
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
    # ---- issue 25: found by the second independent fuzz
    # the hand-out never deletes what it did not write
    opt("handout", "--out", {}, base=("--course", VICTIM_COURSE, "--force"),
        extra={"course_notebooks": ([VICTIM_COURSE + "/notebooks"], False),
               "course_solutions": ([VICTIM_COURSE + "/notebooks/solutions"], False),
               "course_data": ([VICTIM_COURSE + "/data"], False),
               "course_itself": ([VICTIM_COURSE], False),
               "unrelated_folder": ([UNRELATED_DIR], False)}),
    opt("handout", "--course", {}, base=("--out", EMPTY_COURSE_OUT),
        extra={"no_chapters": ([EMPTY_COURSE], False)}),
    # horizons in controller names are checked like --H, never clipped
    opt("scenario", "--controllers", {}, extra={
        "h_over_T": (["acmpc_h51"], False), "h999_and_h50": (["acmpc_h999,acmpc_h50"], False),
        "exact_over_T": (["acmpc_exact_h51"], False), "nmpc_over_T": (["nmpc_h51"], False),
        "h_zero": (["acmpc_h0"], False), "h_5000_digits": (["acmpc_h" + "9" * 5000], False),
        "h_plus": (["acmpc_h+5"], False), "h2": (["acmpc_h2"], True)}),
    # a horizon listed twice would run twice (shoot, bench) or be merged (scenario)
    opt("shoot", "--H", {}, extra={"twice": (["5", "5"], False)}),
    opt("scenario", "--H", {}, base=("2",), extra={"twice": (["5", "5"], False)}),
    opt("bench", "--horizons", {}, extra={"twice": (["1,1"], False)}),
    # options the chosen scenario or controllers do not use are rejected
    opt("scenario", "--pid-omega", {}, extra={"no_pid": (["10"], False)}),
    opt("scenario", "--pid-omega", {}, base=("3", "--controllers", "pid", "--noise-sigma", "0"),
        extra={"cap": (["60"], True), "above_cap": (["100"], False)}),
    opt("scenario", "--rho", {}, base=("3", "--controllers", "pid"),
        extra={"pid_only": (["2"], False)}),
    opt("scenario", "--controllers", {}, base=("4", "--extension"),
        extra={"drops_extension": (["acmpc"], False)}),
    opt("scenario", "--controllers", {}, base=("1", "--H", "5"),
        extra={"H_unused": (["acmpc_h10"], False)}),
    opt("scenario", "--controllers", {}, base=("2", "--H", "5"),
        extra={"H_unused": (["acmpc_h10"], False)}),
    opt("scenario", "--controllers", {}, extra={"twice": (["acmpc,acmpc"], False)}),
    opt("scenario", "--seeds", {}, base=("3", "--controllers", ",".join(
        f"acmpc_h{h}" for h in range(1, 8))), extra={"runs_cap": (["200"], False)}),
    opt("scenario", "--jobs", {}, base=("1", "--scheduler", "127.0.0.1:1"),
        extra={"with_scheduler": (["2"], False)}),
    # every network wait has a deadline; no traceback from any scheduler string
    opt("scenario", "--scheduler", {}, extra={
        "silent": ([silent_scheduler()], False),
        "silent_tcp": (["tcp://" + silent_scheduler()], False),
        "inproc": (["inproc://127.0.0.1/1"], False), "refused": (["127.0.0.1:1"], False),
        "ucx": (["ucx://127.0.0.1:1"], False), "port_huge": (["127.0.0.1:99999"], False)}),
    # H and T together: the memory and time of a request are capped
    opt("oned", "--H", {}, base=("--T", "10000"), extra={"H_T_10000": (["10000"], False)}),
    opt("oned", "--H", {}, base=("--T", "2000"), extra={"H_T_2000": (["2000"], False)}),
    opt("oned", "--H", {}, base=("--T", "100"), extra={"H_T_100": (["100"], True)}),
    # numbers parse as typed: negative floats in every form after an option
    opt("oned", "--target", {}, extra={"neg_exp": (["-1e-3"], True), "neg_dot": (["-5."], True),
                                       "neg_E": (["-1E+1"], True)}),
    opt("oned", "--target=-1e-3", {}, extra={"equals": ([], True)}),
    opt("model", "--q", {}, extra={"neg_forms": (["-5.", "-1e-3"], True)}),
    opt("model", "--dq", {}, extra={"neg_forms": (["-1E-3", "-.5"], True)}),
    opt("simulate", "--q", {}, extra={"neg_forms": (["-5.", "-1e-3"], True)}),
    opt("simulate", "--dq", {}, extra={"neg_forms": (["-1e-3", "-2.5e0"], True)}),
    opt("simulate", "--table", {}, extra={"neg_exp": (["-6.5e-1"], True)}),
    opt("plan", "--table-height", {}, extra={"neg_exp": (["-6.5e-1"], True)}),
    opt("scenario", "--table-offset", {}, extra={"neg_exp": (["-1e-3"], True)}),
    opt("shoot", "--start", {}, extra={"neg_forms": (["-5.", "-1e-3"], None)}),
    # a huge duration is a clean error, not an OverflowError
    opt("simulate", "--duration", {}, extra={"1e308": (["1e308"], False),
                                             "1e300": (["1e300"], False)}),
    # abbreviations are refused (the full name only)
    opt("scenario", "--noise", {}, extra={"abbrev": (["0"], False)}),
    opt("plan", "--table", {}, extra={"abbrev": (["-0.6"], False)}),
    opt("oned", "--ta", {}, extra={"abbrev": (["1"], False)}),
    # documented caps are reachable: the physics runs at the cap
    opt("simulate", "--dq", {}, base=("--duration", "0.01", "--tau", "0.001"),
        extra={"at_cap": (["200", "200"], True), "above_cap": (["1000", "1000"], False)}),
    opt("scenario", "--pid-omega", {}, base=("3", "--controllers", "pid"),
        extra={"above_cap": (["1000"], False)}),
    # --only with an unknown chapter is an error, not silently dropped
    opt("figures", "--only", {}, extra={"known_and_unknown": (["00", "99"], False)}),
    opt("book", "--only", {}, extra={"known_and_unknown": (["00", "99"], False)}),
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
