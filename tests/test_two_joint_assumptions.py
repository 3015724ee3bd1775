"""Where the library still assumes two joints: the to-do list of issue 27, as a ratchet.

Issue 27 ("any serial arm from a URDF") wants no stage outside the two-link model to assume
``n = 2``: every shape is read from the arm model (``arm.n``, ``arm.dim``). This test scans
the library's *code* (comments and strings, docstrings included, are skipped) for the telltale
patterns below and compares what it finds with :data:`TODO`, today's list.

**The list may only shrink.** A new occurrence fails the test (read ``n`` from the model
instead). Removing one also fails until its count in :data:`TODO` is lowered (or its entry
deleted), so the list stays the truth. The patterns catch the telltale spellings, not every
assumption (a stage can assume two joints without spelling one); the full check is issue 27's
"run every stage on the three-link planar arm". Skipped on purpose:

* ``arm/robot.py`` (the exact two-link model) and ``arm/lagrange.py`` (its symbolic twin):
  they *are* the two-joint model.
* Lines marked ``# two-link only``: code that runs only for :class:`TwoLinkArm` behind an
  ``isinstance`` check (the simulator's unrolled fast path).
"""

from __future__ import annotations

import io
import re
import tokenize
from collections import Counter
from pathlib import Path

import acmpc_lib

ROOT = Path(acmpc_lib.__file__).parent
EXEMPT_FILES = {"arm/robot.py", "arm/lagrange.py"}
MARKER = "# two-link only"

_I0 = r"\[\s*(?:\.\.\.\s*,\s*)?0\s*\]"
_I1 = r"\[\s*(?:\.\.\.\s*,\s*)?1\s*\]"
#: The patterns, matched on each line's code tokens joined by spaces.
PATTERNS = {
    # a shape literal (2,) or (2, 2) (joint vectors, 2x2 matrices, k = 2 by n = 2 prefixes)
    "shape (2,)/(2, 2)": re.compile(r"\(\s*2\s*,\s*(?:2\s*)?\)"),
    # an array of K rows of two joints (K = 2 counts above), or of two entries
    "array (K, 2)": re.compile(r"np\s*\.\s*(?:zeros|ones|empty|full)\s*\(\s*\((?!\s*2\s*,)"
                               r"\s*[\w.+*-]+\s*,\s*2\s*\)"),
    "array of 2": re.compile(r"np\s*\.\s*(?:zeros|ones|empty|eye)\s*\(\s*2\s*[,)]"),
    # a check that the last axis has two entries
    "shape[1] == 2": re.compile(r"shape\s*\[\s*-?1\s*\]\s*[!=]=\s*2\b"),
    # a loop or a reshape over two joints
    "range(2)": re.compile(r"\brange\s*\(\s*2\s*\)"),
    "reshape(.., 2)": re.compile(r"\breshape\s*\([^\n]*?,\s*2\s*[,)]"),
    # joint 0 and joint 1 of the same vector on one line: q[0], q[1] / q[..., 0] ... q[..., 1]
    # attributes only the two-link model has (not in the ArmModel protocol)
    "arm.params/constants/elbow": re.compile(r"\barm\s*\.\s*(?:params|constants|"
                                             r"elbow_position)\b"),
    "q[0], q[1]": re.compile(r"\b(?P<v>(?:d{0,2}q|u|x|w|new|applied)\w*)\s*" + _I0
                             + r"[^\n]*?\b(?P=v)\s*" + _I1),
}

#: Today's occurrences (file under acmpc_lib/, pattern) -> count: the to-do list of issue 27.
#: It may only shrink.
TODO = {
    ("arm/animation.py", "arm.params/constants/elbow"): 8,  # draws the two-link arm
    ("arm/animation.py", "array of 2"): 1,  # the drawing of the two-link arm (shoulder at 0)
    ("arm/animation.py", "q[0], q[1]"): 1,  # the table's x range in the planar picture
    ("exercises/ch04.py", "arm.params/constants/elbow"): 3,
    ("exercises/ch04.py", "array (K, 2)"): 1,
    ("exercises/ch04.py", "array of 2"): 2,
    ("exercises/ch04.py", "shape (2,)/(2, 2)"): 1,
    ("exercises/ch05.py", "arm.params/constants/elbow"): 2,
    ("exercises/ch08.py", "shape (2,)/(2, 2)"): 3,
    ("exercises/ch11.py", "array of 2"): 1,
    ("exercises/ch11.py", "range(2)"): 1,
    ("exercises/ch11.py", "shape (2,)/(2, 2)"): 2,
}


def _code_lines(source: str) -> dict[int, str]:
    """Line number -> the line's code tokens (no comments, no strings) joined by spaces;
    lines carrying :data:`MARKER` are left out."""
    lines: dict[int, list[str]] = {}
    skip = {tokenize.COMMENT, tokenize.STRING}
    skip |= {getattr(tokenize, "FSTRING_MIDDLE", tokenize.STRING)}
    marked = {i + 1 for i, line in enumerate(source.splitlines()) if MARKER in line}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type in skip or tok.start[0] in marked:
            continue
        lines.setdefault(tok.start[0], []).append(tok.string)
    return {n: " ".join(toks) for n, toks in lines.items()}


def occurrences(root: Path) -> tuple[Counter, list[tuple[str, str, int, str]]]:
    """Counts per (file, pattern) under ``root``, and each hit as (file, pattern, line, code)."""
    counts: Counter = Counter()
    hits: list[tuple[str, str, int, str]] = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        if rel in EXEMPT_FILES:
            continue
        for line, code in _code_lines(path.read_text()).items():
            for name, pattern in PATTERNS.items():
                found = len(pattern.findall(code))
                if found:
                    counts[(rel, name)] += found
                    hits.append((rel, name, line, code))
    return counts, hits


def test_the_two_joint_todo_list_only_shrinks():
    counts, hits = occurrences(ROOT)
    grown = {k for k, v in counts.items() if v > TODO.get(k, 0)}
    assert not grown, ("new code assumes two joints (read n from the arm model instead):\n"
                       + "\n".join(f"acmpc_lib/{f}:{line} [{name}] {code}"
                                   for f, name, line, code in hits if (f, name) in grown))
    shrunk = {k: (TODO[k], counts.get(k, 0)) for k in TODO if counts.get(k, 0) < TODO[k]}
    assert not shrunk, ("fewer two-joint assumptions than listed (well done): lower these "
                        f"counts in TODO (listed, found): {shrunk}")


def test_the_scanner_finds_each_pattern_and_skips_comments_strings_and_markers(tmp_path):
    """The ratchet is not vacuous: each pattern fires on a fake module, and comments,
    docstrings and marked lines do not count."""
    (tmp_path / "stage").mkdir()
    (tmp_path / "stage" / "fake.py").write_text(
        '"""A docstring with (2,) and q[0], q[1]."""\n'
        "import numpy as np\n"
        "# a comment with np.zeros(2)\n"
        "def f(q, x, T):\n"
        "    assert q.shape == (2,) and x.shape[1] != 2\n"
        "    a = np.zeros((T, 2)) + np.eye(2)\n"
        "    b = [q[0], q[1]] + [q[..., 0] * q[..., 1] for _ in range(2)]\n"
        "    c = x.reshape(T, 2)\n"
        "    d = q[0] + q[1]  # two-link only\n"
        "    e = config.arm.params.l1 + arm.elbow_position(q)\n"
        "    return a, b, c, d, e\n")
    counts, _ = occurrences(tmp_path)
    found = {name: counts[("stage/fake.py", name)] for name in PATTERNS}
    assert found == {"shape (2,)/(2, 2)": 1, "array (K, 2)": 1, "array of 2": 1,
                     "shape[1] == 2": 1, "range(2)": 1, "reshape(.., 2)": 1, "q[0], q[1]": 2,
                     "arm.params/constants/elbow": 2}
