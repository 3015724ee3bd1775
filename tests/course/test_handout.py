"""The student hand-out: nothing solution-like reaches it, it installs, a chapter runs."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from acmpc_lib.cli import main
from acmpc_lib.course.chapters import SOLUTION_TAGS
from acmpc_lib.course.execute import execute_notebook, kernel_env
from acmpc_lib.course.handout import MARKER, build_handout
from tests.course.synthetic import write_course

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def handout(tmp_path_factory):
    out = tmp_path_factory.mktemp("handout") / "class"
    assert main(["handout", "--out", str(out), "--course", str(ROOT)]) == 0
    return out


def _lines(nb) -> set[str]:
    return {ln.strip() for c in nb.cells for ln in c.source.splitlines()}


def _solution_lines() -> dict[str, set[str]]:
    """Chapter file name -> the lines its solution notebook has and the chapter does not."""
    lines = {}
    for sol in sorted((ROOT / "notebooks" / "solutions").glob("*_solutions.ipynb")):
        name = sol.name.replace("_solutions", "")
        chapter = _lines(nbformat.read(ROOT / "notebooks" / name, 4))
        lines[name] = {ln for ln in _lines(nbformat.read(sol, 4))
                       if len(ln) >= 8 and ln not in chapter and not ln.startswith("assert")}
    return lines


def test_nothing_solution_like_reaches_the_handout(handout):
    solved = _solution_lines()
    assert any(solved.values()), "the solution notebooks differ from their chapters somewhere"
    assert not [p for p in handout.rglob("*") if "solution" in p.name.lower()]
    notebooks = sorted((handout / "notebooks").glob("*.ipynb"))
    assert [p.name for p in notebooks] == sorted(
        p.name for p in (ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
    leaked = {}
    for path in notebooks:
        nb = nbformat.read(path, 4)
        nbformat.validate(nb)
        assert nb.metadata["acmpc"] == {"chapter": path.stem, "student": ""}
        for cell in nb.cells:
            assert not set(cell.metadata.get("tags", [])) & SOLUTION_TAGS
            if cell.cell_type == "code":
                assert cell.outputs == [] and cell.execution_count is None
        hits = _lines(nb) & solved.get(path.name, set())
        if hits:
            leaked[path.name] = sorted(hits)[:3]
    assert not leaked
    all_solved = set().union(*solved.values())
    for name in ("README.md", "environment.txt"):
        assert not {ln.strip() for ln in (handout / name).read_text().splitlines()} & all_solved
    readme = (handout / "README.md").read_text()
    assert "pip install -r environment.txt" in readme and "jupyter lab notebooks/" in readme
    assert not (handout / "acmpc_lib" / "course").exists()


def test_solution_tagged_cells_are_dropped(tmp_path):
    course = write_course(tmp_path / "course")
    nb = nbformat.read(course / "notebooks" / "01_demo.ipynb", 4)
    nb.cells.insert(4, nbformat.v4.new_code_cell("ANSWER = 42  # the solution",
                                                 metadata={"tags": ["solution"]}))
    nbformat.write(nb, course / "notebooks" / "01_demo.ipynb")
    h = build_handout(course, tmp_path / "out")
    text = (h.out / "notebooks" / "01_demo.ipynb").read_text()
    assert "the solution" not in text and "check_answer(ANSWER)" in text
    assert (h.out / "data" / "note.txt").is_file()


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_refuses_a_non_empty_folder_without_force(tmp_path, capsys):
    course = write_course(tmp_path / "course")
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("keep me")
    assert main(["handout", "--out", str(out), "--course", str(course)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert (out / "old.txt").read_text() == "keep me"


def test_force_refuses_a_folder_that_is_not_an_earlier_handout(tmp_path, capsys):
    course = write_course(tmp_path / "course")
    out = tmp_path / "thesis"
    (out / "chapters").mkdir(parents=True)
    (out / "chapters" / "intro.tex").write_text("months of work")
    assert main(["handout", "--out", str(out), "--course", str(course), "--force"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not an earlier hand-out" in err[0] and MARKER in err[0]
    assert _files(out) == {"chapters/intro.tex": b"months of work"}


def test_force_replaces_an_earlier_handout_but_not_files_added_to_it(tmp_path, capsys):
    course = write_course(tmp_path / "course")
    out = tmp_path / "class"
    assert main(["handout", "--out", str(out), "--course", str(course)]) == 0
    assert (out / MARKER).is_file()
    (out / "notebooks" / "01_demo.ipynb").write_text("stale")
    (out / "acmpc_lib" / "__pycache__").mkdir(exist_ok=True)
    (out / "acmpc_lib" / "__pycache__" / "x.pyc").write_bytes(b"cache")
    assert main(["handout", "--out", str(out), "--course", str(course), "--force"]) == 0
    assert (out / "notebooks" / "01_demo.ipynb").read_text() != "stale"
    assert not list(tmp_path.glob(".class.*")), "the temporary siblings are gone"
    (out / "grades.csv").write_text("alice,10")
    capsys.readouterr()
    assert main(["handout", "--out", str(out), "--course", str(course), "--force"]) == 2
    err = capsys.readouterr().err
    assert "not written by the hand-out" in err and "grades.csv" in err
    assert (out / "grades.csv").read_text() == "alice,10"


@pytest.mark.parametrize("where", ["notebooks", "notebooks/solutions", "data", ".",
                                   "class", ".."])
def test_out_inside_or_around_the_course_is_refused_before_anything_is_touched(
        tmp_path, capsys, where):
    course = write_course(tmp_path / "course")
    (course / "notebooks" / "solutions").mkdir()
    (course / "notebooks" / "solutions" / "01_demo_solutions.ipynb").write_text("{}")
    before = _files(tmp_path)
    out = (course / where) if where != ".." else tmp_path
    assert main(["handout", "--out", str(out), "--course", str(course), "--force"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "refusing --out" in err[0], err
    assert _files(tmp_path) == before
    assert not (course / "class").exists()


def test_an_empty_course_leaves_nothing_behind(tmp_path, capsys):
    course = tmp_path / "course"
    (course / "notebooks").mkdir(parents=True)
    out = tmp_path / "class"
    assert main(["handout", "--out", str(out), "--course", str(course)]) == 2
    assert "no chapter notebooks" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["course"]


def test_a_failed_build_leaves_nothing_behind_and_keeps_the_earlier_handout(
        tmp_path, monkeypatch):
    import acmpc_lib.course.handout as handout_mod

    course = write_course(tmp_path / "course")
    out = tmp_path / "class"
    build_handout(course, out)
    before = _files(out)

    def broken(root, folder, chapters, nbformat):
        (folder / "notebooks").mkdir()
        (folder / "notebooks" / "half.ipynb").write_text("{")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(handout_mod, "_write", broken)
    with pytest.raises(OSError):
        build_handout(course, out, force=True)
    assert _files(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["class", "course"]


def test_handout_installs(handout, tmp_path):
    """pip resolves the hand-out as the package ``acmpc`` (a dry run: no real install)."""
    copy = tmp_path / "copy"
    shutil.copytree(handout, copy)
    report = tmp_path / "report.json"
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "--dry-run", "--no-deps",
                           "--quiet", "--report", str(report), "-e", str(copy)],
                          capture_output=True, text=True, timeout=100)
    assert proc.returncode == 0, proc.stderr[-2000:]
    installs = json.loads(report.read_text())["install"]
    assert [i["metadata"]["name"] for i in installs] == ["acmpc"]
    requirements = (copy / "environment.txt").read_text().splitlines()
    assert "-e ." in requirements and any(r.startswith("nbclient==") for r in requirements)


def test_a_handout_chapter_executes_with_the_handout_library(handout, tmp_path):
    copy = tmp_path / "class"
    shutil.copytree(handout, copy)
    nb = nbformat.read(copy / "notebooks" / "01_komo_structure.ipynb", 4)
    nb.cells.append(nbformat.v4.new_code_cell("import acmpc_lib; print(acmpc_lib.__file__)"))
    env = kernel_env({"MPLBACKEND": "Agg"})
    env["PYTHONPATH"] = str(copy)
    run = execute_notebook(nb, copy / "notebooks", timeout=100, env=env, allow_errors=False)
    assert run.status == "ok", run.detail
    printed = nb.cells[-1].outputs[0]["text"].strip()
    assert Path(printed).resolve().is_relative_to(copy.resolve())
