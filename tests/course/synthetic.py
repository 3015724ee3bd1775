"""A tiny synthetic course (one chapter, two cheap exercises) for the grader tests."""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

CHECKS = '''from acmpc_lib.exercises import correct, not_yet

def check_answer(x):
    if x == 42:
        return correct("1.1 the answer", "42 it is.")
    return not_yet("1.1 the answer", f"{x} is not it.", "think of a famous number.")

def check_name(name):
    if not isinstance(name, str):
        raise TypeError(f"name must be a string, got {type(name).__name__}")
    if name == "arm":
        return correct("1.2 the name", "the arm it is.")
    return not_yet("1.2 the name", f"{name!r} is not it.", "what slides on the table?")
'''

#: the same checks as the course's own module ``checks/demo_checks.py`` (what the grader runs)
CHECKS_MODULE = CHECKS.replace("import correct, not_yet", "import correct, handover, not_yet"
                               ).replace("def check_", "@handover\ndef check_")
IMPORT_CHECKS = "from demo_checks import check_answer, check_name"

EX1 = "# EXERCISE: modify here\nANSWER = {answer}\nfb = check_answer(ANSWER)\nprint(fb)"
EX2 = "# EXERCISE: modify here\nNAME = {name!r}\ncheck_name(NAME)"


def chapter(answer: object = 0, name: object = "", *, ex1_prefix: str = "",
            drop_check_1: bool = False, module: bool = False,
            ex2_prefix: str = "") -> nbformat.NotebookNode:
    """The chapter ``01_demo`` as a student may hand it in (answers edited in place).

    module: the checks come from the course's ``checks/demo_checks.py`` (as the grader
    needs: checks defined in the notebook are the student's code), else from a cell."""
    intro = "# Chapter 1: a demo\n\nMath: $x^2 + y_t$ and\n\n$$\\int_0^1 t\\,dt$$"
    cells = [new_markdown_cell(intro),
             new_code_cell(IMPORT_CHECKS if module else CHECKS),
             new_markdown_cell("### Exercise 1.1: the answer\n\nSet `ANSWER`."),
             new_code_cell(ex1_prefix + EX1.format(answer=answer)),
             new_markdown_cell("### Exercise 1.2: the name"),
             new_code_cell(ex2_prefix + EX2.format(name=name))]
    if drop_check_1:
        del cells[3]
    nb = new_notebook(cells=cells)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    return nb


def write_course(root: Path) -> Path:
    """A course folder ``root`` with ``notebooks/01_demo.ipynb`` (the hand-out version) and
    its checks in ``checks/demo_checks.py``."""
    (root / "notebooks").mkdir(parents=True)
    (root / "checks").mkdir()
    (root / "checks" / "demo_checks.py").write_text(CHECKS_MODULE)
    (root / "data").mkdir()
    (root / "data" / "note.txt").write_text("data beside the notebooks\n")
    nbformat.write(chapter(module=True), root / "notebooks" / "01_demo.ipynb")
    return root


FIGURES = [
    "import matplotlib.pyplot as plt\nfig, axes = plt.subplots(1, 2)\n"
    "fig.suptitle('Scenario 3: joint angles')\naxes[0].set_title('joint 1')\n"
    "axes[1].set_title('joint 2')\nplt.show()",
    "fig, ax = plt.subplots()\nax.plot([0, 1])\nax.set_title(f'Contact force, k = {2}')\n"
    "plt.show()",
    "fig, ax = plt.subplots()\nax.plot([1, 0])\nplt.show()",
    "for i in range(2):\n    fig, ax = plt.subplots()\n    ax.set_title('Contact force, k = 2')\n"
    "    plt.show()",
    "import ipywidgets as widgets\n\ndef draw(a=3):\n    fig, ax = plt.subplots()\n"
    "    ax.plot([0, a])\n    ax.set_title(f'slope a = {a}')\n    plt.show()\n\n"
    "widgets.interact(draw, a=widgets.IntSlider(3, 1, 9));",
    "from IPython.display import Markdown, display\n"
    "display(Markdown(f'The slope is $a = {3}$ and $$\\\\sum_i a_i^2$$'))",
]


def figure_chapter() -> nbformat.NotebookNode:
    """A chapter ``03_plots`` with titled, untitled, duplicate and widget figures."""
    nb = new_notebook(cells=[new_markdown_cell("# Chapter 3: plots\n\n*Thesis section 5.2.*")]
                      + [new_code_cell(src) for src in FIGURES])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    return nb
