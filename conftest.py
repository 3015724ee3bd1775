"""Root conftest: headless matplotlib for the tests and for every notebook kernel nbval starts;
notebooks another test already executes in full are not run a second time by nbval."""

import os
from pathlib import Path

os.environ["MPLBACKEND"] = "Agg"

ROOT = Path(__file__).resolve().parent
# executed cell by cell, with the same "no cell raises" check as nbval, by the grader test
# (tests/course/test_grade.py::test_real_widget_chapter: hand-out and solution of chapter 7)
GRADED_BY_TESTS = {ROOT / "notebooks" / "07_closed_loop.ipynb",
                   ROOT / "notebooks" / "solutions" / "07_closed_loop_solutions.ipynb"}


def pytest_ignore_collect(collection_path, config):
    if collection_path in GRADED_BY_TESTS:
        return True
    return None


# Files in the order xdist hands them to the two workers (``--dist loadfile`` with
# ``--no-loadscope-reorder``): the longest first, so no long file starts last and leaves one
# worker idle. Measured with ``pytest --durations=0`` (seconds summed per file, longest
# first); a file not listed runs after these, in collection order.
LONGEST_FIRST = [
    "notebooks/solutions/06_forward_shooting_solutions.ipynb",
    "notebooks/06_forward_shooting.ipynb",
    "tests/browser/test_lab.py",
    "tests/studies/test_sweep.py",
    "tests/studies/test_smooth_loop.py",
    "tests/course/test_grade.py",
    "tests/studies/test_shooting_task.py",
    "tests/cli/test_fuzz.py",
    "tests/course/test_figures.py",
    "tests/course/test_book.py",
    "notebooks/solutions/09_sliding_extension_solutions.ipynb",
    "notebooks/solutions/11_nonlinear_mpc_solutions.ipynb",
    "notebooks/09_sliding_extension.ipynb",
    "notebooks/11_nonlinear_mpc.ipynb",
    "tests/browser/test_site.py",
    "tests/course/test_handout.py",
    "notebooks/solutions/10_solvers_and_speed_solutions.ipynb",
    "notebooks/10_solvers_and_speed.ipynb",
    "tests/cli/test_student_mistakes.py",
    "tests/exercises/test_ch06.py",
    "tests/controllers/test_sliding_extension.py",
    "tests/mpc/test_nmpc.py",
    "notebooks/04_two_link_model.ipynb",
    "tests/exercises/test_ch05.py",
    "tests/studies/test_scenarios.py",
    "tests/solvers/test_solvers.py",
    "tests/cli/test_shoot.py",
    "tests/studies/test_scenarios_nmpc.py",
    "notebooks/08_stiffness_stability.ipynb",
    "notebooks/solutions/04_two_link_model_solutions.ipynb",
    "tests/cli/test_bench.py",
    "notebooks/solutions/08_stiffness_stability_solutions.ipynb",
]


def pytest_collection_modifyitems(config, items):
    rank = {path: i for i, path in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(rank)))
