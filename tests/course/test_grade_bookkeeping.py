"""The grader's deadline and bookkeeping (issue 23): a hard whole-notebook deadline,
checkpoints, duplicates, unique feedback files, CSV formulas, outputs checked before the
first kernel, rows appended as submissions finish, --resume, --jobs 2 = --jobs 1."""

from __future__ import annotations

import contextlib
import csv
import io
import json
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell

from acmpc_lib.cli import main
from acmpc_lib.course import grade as grade_mod
from acmpc_lib.course.chapters import load_chapters
from acmpc_lib.course.grade import (
    ExerciseResult,
    SubmissionResult,
    csv_safe,
    expand,
    feedback_name,
    grade_file,
    write_feedback,
    write_gradebook,
)
from tests.course.synthetic import chapter, write_course


def sub(*args, **kw):
    return chapter(*args, module=True, **kw)


def test_the_deadline_is_a_wall_clock_limit_whatever_the_cell_count(tmp_path):
    """40 cells of 0.4 s each, 1.5 s for the notebook: each cell is shorter than the one
    second the old per-cell minimum gave, so only a whole-notebook deadline stops it."""
    course = write_course(tmp_path / "course")
    nb = sub(42, "arm")
    nb.cells[1:1] = [new_code_cell("import time\ntime.sleep(0.4)") for _ in range(40)]
    path = tmp_path / "slow_01_demo.ipynb"
    nbformat.write(nb, path)
    r = grade_file(path, load_chapters(course), course, timeout=1.5)
    assert r.status == "timeout", r.detail
    assert "within 1.5 s" in r.detail
    stopped = int(r.detail.rstrip(")").split("cell ")[-1])
    assert 1 <= stopped < 40
    assert {e.verdict for e in r.exercises.values()} == {"error"}


def test_checkpoints_are_skipped_and_duplicates_graded_once(tmp_path):
    (tmp_path / "alice").mkdir()
    real = tmp_path / "alice" / "alice_01_demo.ipynb"
    nbformat.write(sub(), real)
    (tmp_path / "alice" / ".ipynb_checkpoints").mkdir()
    nbformat.write(sub(), tmp_path / "alice" / ".ipynb_checkpoints" /
                   "alice_01_demo-checkpoint.ipynb")
    nbformat.write(sub(), tmp_path / "bob_01_demo-checkpoint.ipynb")
    files = expand([str(tmp_path), str(real), str(tmp_path / "alice" / ".." / "alice" /
                                                  "alice_01_demo.ipynb")])
    assert files == [real]


def result(student: str, file: str = "x_01_demo.ipynb", message: str = "fine") -> SubmissionResult:
    return SubmissionResult(file, student, "01_demo", "ok", "every cell ran",
                            {"1.1": ExerciseResult("1.1", "the answer", "solved", message)})


def test_feedback_files_are_unique_per_student(tmp_path):
    names = ["bob smith", "bob_smith", "Bob_smith", "..", "a/b", "bob_smith-1a2b3c4d"]
    assert len({feedback_name(n).lower() for n in names}) == len(names)
    assert feedback_name("alice") == "alice"
    written = write_feedback([result(n, f"{i}.ipynb") for i, n in enumerate(names)], tmp_path)
    assert len({p.name for p in written.values()}) == len(names)
    assert all(p.parent == tmp_path for p in written.values())
    assert "bob smith" in written["bob smith"].read_text()


def test_csv_cells_cannot_be_formulas(tmp_path):
    evil = '=HYPERLINK("http://x.example/?"&A1,"click")'
    out = tmp_path / "g.csv"
    write_gradebook([result(evil, "a.ipynb", "-1 is not it"), result("+bob", "b.ipynb"),
                     result("@carl", "c.ipynb")], out)
    rows = list(csv.DictReader(out.open()))
    assert [r["student"] for r in rows] == ["'" + evil, "'+bob", "'@carl"]
    assert rows[0]["message"] == "'-1 is not it"
    assert csv_safe("alice") == "alice"
    # --resume reads them back as they were
    assert [r.student for r in grade_mod.read_gradebook(out)] == [evil, "+bob", "@carl"]


def never(*_, **__):
    raise AssertionError("a kernel was started before the outputs were checked")


@pytest.mark.parametrize("out", [".", "/", "folder", "/proc/acmpc_no/g.csv", "/dev/null/g.csv"])
def test_out_is_validated_before_the_first_kernel(out, tmp_path, monkeypatch, capsys):
    course = write_course(tmp_path / "course")
    nbformat.write(sub(), tmp_path / "a_01_demo.ipynb")
    (tmp_path / "folder").mkdir()
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(grade_mod, "grade_file", never)
    code = main(["grade", str(tmp_path / "a_01_demo.ipynb"), "--course", str(course),
                 "--out", out, "--jobs", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len([e for e in err if not e.startswith("grade: ")]) == 1, err
    assert "Traceback" not in "\n".join(err)


def grade_cli(args: list[str]) -> dict:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["grade", *args, "--json"])
    assert code == 0
    return json.loads(buf.getvalue())


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("three")
    course = write_course(tmp / "course")
    subs = tmp / "subs"
    subs.mkdir()
    nbformat.write(sub(42, "arm"), subs / "ann_01_demo.ipynb")
    nbformat.write(sub(7, "arm"), subs / "ben_01_demo.ipynb")
    nbformat.write(sub(42, 3), subs / "cat_01_demo.ipynb")
    return tmp, course, subs


def test_jobs_2_gives_the_same_gradebook_as_jobs_1(three):
    tmp, course, subs = three
    for jobs in ("1", "2"):
        grade_cli([str(subs), "--course", str(course), "--out", str(tmp / f"g{jobs}.csv"),
                   "--jobs", jobs, "--timeout", "60"])
    one, two = (tmp / "g1.csv").read_text(), (tmp / "g2.csv").read_text()
    assert one == two and len(one.splitlines()) == 1 + 3 * 2
    fb1 = sorted(p.name for p in (tmp / "g1_feedback").iterdir())
    assert fb1 == sorted(p.name for p in (tmp / "g2_feedback").iterdir())
    assert (tmp / "g1_feedback" / "ann.md").read_text() == \
        (tmp / "g2_feedback" / "ann.md").read_text()


def test_rows_are_appended_as_graded_a_crash_keeps_them_and_resume_skips_them(
        three, monkeypatch):
    tmp, course, subs = three
    out = tmp / "crash.csv"
    real = grade_mod.grade_file
    graded: list[str] = []

    def crash_on_second(path, *a, **kw):
        if graded:
            rows = list(csv.DictReader(out.open()))
            assert {r["student"] for r in rows} == {"ann"}   # already on disk
            raise KeyboardInterrupt
        graded.append(Path(path).name)
        return real(path, *a, **kw)

    monkeypatch.setattr(grade_mod, "grade_file", crash_on_second)
    code = main(["grade", str(subs), "--course", str(course), "--out", str(out), "--jobs", "1"])
    assert code == 130
    assert {r["student"] for r in csv.DictReader(out.open())} == {"ann"}

    again: list[str] = []

    def counting(path, *a, **kw):
        again.append(Path(path).name)
        return real(path, *a, **kw)

    monkeypatch.setattr(grade_mod, "grade_file", counting)
    res = grade_cli([str(subs), "--course", str(course), "--out", str(out), "--jobs", "1",
                     "--resume"])
    assert again == ["ben_01_demo.ipynb", "cat_01_demo.ipynb"]
    assert [s["student"] for s in res["submissions"]] == ["ann", "ben", "cat"]
    rows = list(csv.DictReader(out.open()))   # in the submissions' order, each once
    assert [(r["student"], r["exercise"]) for r in rows] == [
        (n, e) for n in ("ann", "ben", "cat") for e in ("1.1", "1.2")]
    scores = {s["student"]: s["score"] for s in res["submissions"]}
    assert scores == {"ann": 2, "ben": 1, "cat": 1}


def test_a_dask_cluster_gives_the_same_gradebook(three):
    """--scheduler ADDRESS: the submissions are tasks on a Dask cluster (here one in-process
    worker thread), the gradebook is the local one."""
    distributed = pytest.importorskip("distributed")
    tmp, course, subs = three
    base = tmp / "g1.csv"
    if not base.exists():
        grade_cli([str(subs), "--course", str(course), "--out", str(base), "--jobs", "1"])
    # reached over TCP on loopback: the CLI takes tcp:// and host:port addresses only
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  protocol="tcp://", host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        res = grade_cli([str(subs), "--course", str(course), "--out", str(tmp / "gd.csv"),
                         "--scheduler", cluster.scheduler_address])
    assert [s["student"] for s in res["submissions"]] == ["ann", "ben", "cat"]
    assert (tmp / "gd.csv").read_text() == base.read_text()


def test_an_unreachable_scheduler_is_one_line_before_any_kernel(three, monkeypatch, capsys):
    tmp, course, subs = three
    monkeypatch.setattr(grade_mod, "grade_file", never)
    monkeypatch.setattr(grade_mod, "CONNECT_TIMEOUT_S", 0.3)  # the same error, sooner
    code = main(["grade", str(subs), "--course", str(course), "--out", str(tmp / "gx.csv"),
                 "--scheduler", "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err
    assert code == 2 and "cannot reach the Dask scheduler" in err, err
