"""Root conftest: headless matplotlib and one thread per numerical library for the tests and
for every notebook kernel nbval starts; notebooks another test already executes in full are not
run a second time by nbval."""

import os
import shutil
import sys
import tempfile
from pathlib import Path

from acmpc_lib.course.execute import ONE_THREAD  # the standard library only, no numpy

os.environ["MPLBACKEND"] = "Agg"
# Set here, in the process that starts the xdist workers, so every worker and every kernel
# or subprocess a test starts inherits it: the workers (and their kernels) share the cores
# (the course's own kernels get the same, see ONE_THREAD). A value already set is kept.
for _var, _value in ONE_THREAD.items():
    os.environ.setdefault(_var, _value)

# Bytecode caches on, whatever PYTHONDONTWRITEBYTECODE says (some container images set it):
# without them each xdist worker rewrites the asserts of every test module again in every run
# (collection took 4.9-6.9 s a worker without the caches and 3.1-3.9 s with them, measured
# here), and every kernel and subprocess compiles what it imports. The caches go into the
# clone's __pycache__ folders (ignored by git); the grader's sandbox still writes none
# (acmpc_lib.course.sandbox).
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
sys.dont_write_bytecode = False  # this process too (with -n 0 it imports the test modules)

# One folder of compiled cvxpy step problems (acmpc_lib.mpc.store) for the whole run, made
# here before the workers start, so the workers, the kernels and the subprocesses they start
# read what another compiled instead of each compiling it again; not the user's own folder.
# Removed at the end by the process that made it. A value already set is kept.
_COMPILED_DIR_MADE = None
if "ACMPC_COMPILED_DIR" not in os.environ:
    _COMPILED_DIR_MADE = tempfile.mkdtemp(prefix="acmpc-compiled-")
    os.environ["ACMPC_COMPILED_DIR"] = _COMPILED_DIR_MADE

ROOT = Path(__file__).resolve().parent


def pytest_unconfigure(config):
    if _COMPILED_DIR_MADE is not None and not hasattr(config, "workerinput"):
        shutil.rmtree(_COMPILED_DIR_MADE, ignore_errors=True)


# executed by tests/course/test_chapters.py in one kernel per chapter: the chapter's cells
# once, each exercise as hand-out (stub + check says "not yet") and as solution (solved);
# nbval runs every other notebook (a chapter without a solutions notebook, for example)
MERGED_BY_TESTS = {p for c in (ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb")
                   if (s := ROOT / "notebooks" / "solutions" / f"{c.stem}_solutions.ipynb").exists()
                   for p in (c, s)}


def pytest_ignore_collect(collection_path, config):
    if collection_path in MERGED_BY_TESTS:
        return True
    return None


# Files in the order xdist hands them to the two workers (``--dist loadfile`` with
# ``--no-loadscope-reorder``): the longest first, so no long file starts last and leaves one
# worker idle. Measured with ``pytest --durations=0`` (seconds summed per file, longest
# first); a file not listed runs after these, in collection order.
LONGEST_FIRST = [
    "tests/cli/test_fuzz.py",
    "tests/browser/test_lab.py",
    "tests/studies/test_sweep.py",
    "tests/course/test_grade_bookkeeping.py",
    "tests/course/test_chapters.py::test_chapter_and_solutions_run_and_the_checks_answer[12_six_axis_wipe]",
    "tests/course/test_chapters.py::test_chapter_and_solutions_run_and_the_checks_answer[06_forward_shooting]",
    "tests/studies/test_shooting_task.py",
    "tests/course/test_chapters.py::test_chapter_and_solutions_run_and_the_checks_answer[07_closed_loop]",
    "tests/course/test_chapters.py::test_chapter_and_solutions_run_and_the_checks_answer[11_nonlinear_mpc]",
    "tests/course/test_grade_sandbox.py",
    "tests/browser/test_site.py",
    "tests/course/test_chapters.py::test_chapter_and_solutions_run_and_the_checks_answer[09_sliding_extension]",
    "tests/course/test_figures.py",
    "tests/course/test_execute.py",
    "tests/course/test_chapters.py::test_chapter_and_solutions_run_and_the_checks_answer[08_stiffness_stability]",
    "tests/mpc/test_controller.py",
    "tests/course/test_chapters.py::test_chapter_and_solutions_run_and_the_checks_answer[04_two_link_model]",
    "tests/course/test_chapters.py::test_chapter_and_solutions_run_and_the_checks_answer[10_solvers_and_speed]",
    "tests/course/test_grade.py",
    "tests/studies/test_smooth_loop.py",
    "tests/course/test_book.py",
    "tests/mpc/test_nmpc.py",
    "tests/course/test_grade_handover.py",
    "tests/course/test_handout.py",
    "tests/studies/test_scenarios.py",
    "tests/cli/test_student_mistakes.py",
    "tests/course/test_chapters.py::test_chapter_and_solutions_run_and_the_checks_answer[05_trajectory_generation]",
    "tests/exercises/test_ch05.py",
    "tests/solvers/test_solvers.py",
]


def pytest_collection_modifyitems(config, items):
    rank = {path: i for i, path in enumerate(LONGEST_FIRST)}

    def key(item) -> int:
        for scope in (item.nodeid, item.nodeid.split("[")[0], item.nodeid.split("::")[0]):
            if scope in rank:
                return rank[scope]
        return len(rank)

    items.sort(key=key)


# Tests whose parametrisations are independent units of work for xdist: ``--dist loadfile``
# would give a whole file to one worker, and this one executes a chapter per parameter.
OWN_SCOPE = (
    "tests/course/test_chapters.py::test_chapter_and_solutions_run_and_the_checks_answer",
)


def pytest_xdist_make_scheduler(config, log):
    if config.getoption("dist") != "loadfile":
        return None  # another --dist asked for on the command line: xdist's own
    from xdist.scheduler import LoadFileScheduling

    class FileOrOwnScope(LoadFileScheduling):
        """``--dist loadfile``, except each test of :data:`OWN_SCOPE` is its own unit."""

        def _split_scope(self, nodeid: str) -> str:
            if nodeid.startswith(OWN_SCOPE):
                return nodeid
            return super()._split_scope(nodeid)

    return FileOrOwnScope(config, log)
