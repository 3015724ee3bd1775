"""``acmpc book`` on a synthetic course: offline pages (no script, no external URL), math as
MathML, named figures with an index, exercises with hints, solution cells left out."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest
from bs4 import BeautifulSoup

from tests.course.synthetic import chapter, figure_chapter

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("book")
    (tmp / "notebooks").mkdir()
    demo = chapter()
    demo.cells.insert(4, nbformat.v4.new_code_cell("ANSWER = 42  # SECRET SOLUTION",
                                                   metadata={"tags": ["solution"]}))
    nbformat.write(demo, tmp / "notebooks" / "01_demo.ipynb")
    nbformat.write(figure_chapter(), tmp / "notebooks" / "03_plots.ipynb")
    out = tmp / "site"
    # the build dumps every thread's stack and exits 1 if it is still running after 80 s
    # (alone it takes about 10 s), so a stall says where it is instead of timing out mutely
    watchdog = ("import faulthandler, sys; faulthandler.dump_traceback_later(80, exit=True); "
                "from acmpc_lib.cli import main; sys.exit(main(sys.argv[1:]))")
    proc = subprocess.run([sys.executable, "-c", watchdog, "book", "--course", str(tmp),
                           "--out", str(out), "--json"], capture_output=True, text=True,
                          timeout=100, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr[-6000:]
    return out, json.loads(proc.stdout)


def _soup(path: Path) -> BeautifulSoup:
    return BeautifulSoup(path.read_text(encoding="utf-8"), "html.parser")


def test_pages_need_no_network(site):
    out, result = site
    pages = sorted(out.glob("*.html"))
    assert [p.name for p in pages] == ["01_demo.html", "03_plots.html", "figures.html",
                                       "index.html"]
    for page in pages:
        soup = _soup(page)
        assert not soup.find_all("script"), page
        for tag in soup.find_all(["img", "link", "iframe", "a"]):
            url = tag.get("src") or tag.get("href") or ""
            assert not re.match(r"^(https?:)?//", url), (page.name, url)
            if tag.name == "img":
                assert (out / url).is_file(), (page.name, url)
        assert "@import" not in "".join(s.text for s in soup.find_all("style"))


def test_math_is_mathml(site):
    out, result = site
    assert result["math"]["failed"] == 0 and result["math"]["rendered"] >= 4
    for name in ("01_demo.html", "03_plots.html"):
        soup = _soup(out / name)
        md = " ".join(e.get_text() for e in soup.select(".jp-RenderedMarkdown, "
                                                          ".jp-MarkdownOutput"))
        assert soup.find("math") is not None and "$" not in md, name
    plots = _soup(out / "03_plots.html")
    # the formula of a display(Markdown(...)) output is rendered as well
    assert plots.select_one(".jp-OutputArea-output.jp-RenderedMarkdown math") is not None


def test_exercises_show_hints_but_no_solution(site):
    out, _ = site
    text = (out / "01_demo.html").read_text()
    assert "SECRET SOLUTION" not in text
    assert "Hint: think of a famous number." in text
    landing = _soup(out / "index.html").get_text(" ")
    assert "Exercise 1.1: the answer" in landing and "Exercise 1.2: the name" in landing
    assert "Approximate constrained model predictive control of compliant motion involving " \
           "contact" in landing and "Master thesis" in landing


def test_figures_and_their_index(site):
    out, result = site
    plots = [c for c in result["chapters"] if c["chapter"] == "03_plots"][0]
    assert plots["figures"] == 6
    soup = _soup(out / "figures.html")
    captions = [f.get_text(" ") for f in soup.select("figure figcaption")]
    assert len(captions) == 6 and any("slope a = 3" in c for c in captions)
    chapter_imgs = [i["src"] for i in _soup(out / "03_plots.html").find_all("img")]
    assert "figures/03_slope_a_3.png" in chapter_imgs  # the widget's static default figure
    assert (out / "figures" / "index.md").read_text().count("**03_") == 6
