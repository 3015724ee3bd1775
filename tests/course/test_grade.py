"""The grader on synthetic submissions (solved, unsolved, raising, endless, broken, edited,
with an ipywidgets ``interact``; for a chapter that asks for a function, the function and a
table of its outputs at the check's fixed inputs). A real widget chapter, chapter 7, is graded
in CI (``tests/course/test_grade_solutions.py``: its hand-out, nothing solved, and its
solutions, everything solved)."""

from __future__ import annotations

import contextlib
import csv
import io
import json
from pathlib import Path

import nbformat
import pytest

from acmpc_lib.cli import main
from acmpc_lib.course.grade import MISSING, NOT_YET, SOLVED, feedback_name
from tests.course.synthetic import chapter as _chapter
from tests.course.synthetic import write_course

ROOT = Path(__file__).resolve().parents[2]
# a student who explores with a slider before answering: nbclient's Output-widget mimic
# must handle the interact's comm messages (it raised KeyError(<comm id>) in chapter 7)
WIDGET = ("import ipywidgets as widgets\n\ndef show(a=3):\n    print('a =', a)\n\n"
          "widgets.interact(show, a=widgets.IntSlider(3, 1, 9));\n")


def chapter(*args, **kw):
    """A submission of the synthetic chapter, its checks imported from the course."""
    return _chapter(*args, module=True, **kw)


#: a synthetic chapter ``11_func`` that asks for a function: the library's check of 11.2,
#: which calls it at hidden inputs in a grading kernel
TAYLOR = ("from acmpc_lib.tasks.sliding import TaskConfig\nTASK = TaskConfig()\n\n"
          "def predict(q_bar, q):\n    arm, y0, d = TASK.arm, TASK.table_height, q - q_bar\n"
          "    return float(arm.table_distance(q_bar, y0) + arm.table_distance_jacobian(q_bar) @ d"
          "\n                 + 0.5 * d @ arm.table_distance_hessian(q_bar) @ d)\n")
#: outputs written down for the check's fixed inputs (read from the library), else 0
TABLE = (TAYLOR + "\nfrom acmpc_lib.exercises.ch11 import CHECK_PAIRS\n"
         "KNOWN = {(*qb, *q): predict(qb, q) for qb, q in CHECK_PAIRS}\n"
         "\ndef predict(q_bar, q):\n    return KNOWN.get((*q_bar, *q), 0.0)\n")


def func_chapter(body: str = "def predict(q_bar, q):\n    return 0.0\n"
                 ) -> nbformat.NotebookNode:
    nb = nbformat.v4.new_notebook(cells=[
        nbformat.v4.new_markdown_cell("# Chapter 11: a function"),
        nbformat.v4.new_code_cell("from acmpc_lib.exercises.ch11 import "
                                  "check_second_order_distance"),
        nbformat.v4.new_markdown_cell("### Exercise 11.2: the second-order distance"),
        nbformat.v4.new_code_cell("# EXERCISE: modify here\n" + body
                                  + "fb = check_second_order_distance(predict)\nprint(fb)")])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    return nb


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    """Grade one folder of synthetic submissions through the CLI, once."""
    tmp = tmp_path_factory.mktemp("grade")
    course = write_course(tmp / "course")
    nbformat.write(func_chapter(), course / "notebooks" / "11_func.ipynb")
    sub = tmp / "submissions"
    sub.mkdir()
    nbformat.write(func_chapter(TAYLOR), sub / "taylor_11_func.ipynb")
    nbformat.write(func_chapter(TABLE), sub / "table_11_func.ipynb")
    nbformat.write(chapter(42, "arm"), sub / "solver_01_demo.ipynb")
    nbformat.write(chapter(), sub / "idle_01_demo.ipynb")
    nbformat.write(chapter(42, 7, ex1_prefix="raise RuntimeError('boom')\n"),
                   sub / "raiser_01_demo.ipynb")
    # an endless loop that sleeps: the deadline is the same, and a busy loop would take a
    # core from the rest of the suite for 6 s (tests/course/test_execute.py kills a busy one)
    sleeper = "import time\nwhile True:\n    time.sleep(0.05)\n"
    nbformat.write(chapter(42, "arm", ex1_prefix=sleeper), sub / "looper_01_demo.ipynb")
    nbformat.write(chapter(42, "arm", drop_check_1=True), sub / "deleter_01_demo.ipynb")
    nbformat.write(chapter(42, "arm", ex1_prefix=WIDGET), sub / "slider_01_demo.ipynb")
    (sub / "broken_01_demo.ipynb").write_text("{ this is not json")
    named = chapter(42, "arm")
    named.metadata["acmpc"] = {"chapter": "01_demo", "student": "Dana Doe"}
    nbformat.write(named, sub / "whatever.ipynb")
    nbformat.write(chapter(), sub / "mystery.ipynb")
    out = tmp / "gradebook.csv"
    # 6 s: the looper waits for it; every other synthetic submission runs in about 1 s
    args = [str(sub), "--out", str(out), "--timeout", "6", "--course", str(course), "--json"]
    return tmp, out, args


@pytest.fixture(scope="module")
def result(graded):
    _, _, args = graded
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["grade", *args])
    assert code == 0
    return json.loads(buf.getvalue())


def by_student(result):
    return {s["student"]: s for s in result["submissions"]}


def test_every_submission_gets_a_status(result):
    subs = by_student(result)
    assert set(subs) == {"solver", "idle", "raiser", "looper", "deleter", "slider", "broken",
                         "Dana Doe", "mystery", "taylor", "table"}
    assert subs["solver"]["status"] == "ok" and subs["idle"]["status"] == "ok"
    assert subs["slider"]["status"] == "ok", subs["slider"]["detail"]
    assert subs["raiser"]["status"] == "cell errors"
    assert subs["looper"]["status"] == "timeout"
    assert subs["broken"]["status"] == "not a notebook"
    assert subs["mystery"]["status"] == "unknown chapter"
    assert subs["taylor"]["status"] == "ok" and subs["table"]["status"] == "ok"
    assert result["summary"]["submissions"] == 11


def test_verdicts(result):
    subs = by_student(result)

    def verdicts(name):
        return {k: v["verdict"] for k, v in subs[name]["exercises"].items()}

    assert verdicts("solver") == {"1.1": SOLVED, "1.2": SOLVED}
    assert verdicts("slider") == {"1.1": SOLVED, "1.2": SOLVED}
    assert subs["solver"]["score"] == 2 and subs["solver"]["max_score"] == 2
    assert verdicts("Dana Doe") == {"1.1": SOLVED, "1.2": SOLVED}
    assert verdicts("idle") == {"1.1": NOT_YET, "1.2": NOT_YET}
    assert "Hint: think of a famous number." in subs["idle"]["exercises"]["1.1"]["message"]
    assert subs["idle"]["score"] == 0
    # the raising cell is exercise 1.1's; 1.2's check itself raises on a non-string
    assert verdicts("raiser") == {"1.1": "error", "1.2": "error"}
    assert "RuntimeError: boom" in subs["raiser"]["exercises"]["1.1"]["message"]
    assert "TypeError" in subs["raiser"]["exercises"]["1.2"]["message"]
    assert verdicts("looper") == {"1.1": "error", "1.2": "error"}
    assert "did not finish within 6 s" in subs["looper"]["exercises"]["1.2"]["message"]
    assert verdicts("deleter") == {"1.1": MISSING, "1.2": SOLVED}
    assert verdicts("broken") == {"1.1": "error", "1.2": "error"}
    assert "not a notebook" in subs["broken"]["exercises"]["1.1"]["message"]


def test_a_function_is_graded_at_inputs_the_grader_chose(result):
    """The table of outputs at the check's fixed inputs is right there, but not at the pairs
    drawn from the grader's seed (outside grading it passes: tests/exercises/test_ch11.py)."""
    subs = by_student(result)
    assert subs["taylor"]["exercises"]["11.2"]["verdict"] == SOLVED
    table = subs["table"]["exercises"]["11.2"]
    assert table["verdict"] == NOT_YET, table
    assert "at q_bar" in table["message"] and table["flag"] == ""


def test_gradebook_and_feedback_files(graded, result):
    tmp, out, _ = graded
    rows = list(csv.DictReader(out.open()))
    # one row per student and exercise; the unknown chapter gets one row saying so
    assert len(rows) == 8 * 2 + 1 + 2
    assert {(r["student"], r["exercise"]) for r in rows if r["verdict"] == SOLVED} == {
        ("solver", "1.1"), ("solver", "1.2"), ("Dana Doe", "1.1"), ("Dana Doe", "1.2"),
        ("deleter", "1.2"), ("slider", "1.1"), ("slider", "1.2"), ("taylor", "11.2")}
    assert {r["status"] for r in rows if r["student"] == "looper"} == {"timeout"}
    fb = Path(result["summary"]["feedback_dir"])
    assert fb == tmp / "gradebook_feedback"
    text = (fb / "idle.md").read_text()
    assert "Exercise 1.1" in text and "Hint: think of a famous number." in text
    assert (fb / f"{feedback_name('Dana Doe')}.html").read_text().startswith("<!doctype html>")


@pytest.mark.parametrize("what", ["no such file", "empty folder", "bad timeout"])
def test_bad_grader_input_is_one_line_exit_2(what, tmp_path, capsys):
    course = write_course(tmp_path / "course")
    (tmp_path / "empty").mkdir()
    target = str(tmp_path / ("nothing.ipynb" if what == "no such file" else "empty"))
    timeout = "0" if what == "bad timeout" else "5"
    code = main(["grade", target, "--course", str(course), "--out", str(tmp_path / "g.csv"),
                 "--timeout", timeout])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "g.csv").exists()
