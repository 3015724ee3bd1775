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
