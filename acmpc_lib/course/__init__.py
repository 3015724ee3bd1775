"""The teacher's side of the course: hand-out, grader, course website, named figures.

This package sits at the top of the library next to :mod:`acmpc_lib.cli` (only the CLI
imports it). Modules:

* :mod:`~acmpc_lib.course.chapters` - finding chapter notebooks and their exercises,
* :mod:`~acmpc_lib.course.execute` - running one notebook in a fresh kernel with a deadline,
* :mod:`~acmpc_lib.course.handout` - ``acmpc handout``,
* :mod:`~acmpc_lib.course.grade` - ``acmpc grade``,
* :mod:`~acmpc_lib.course.figures` - figure names and captions (``acmpc figures``),
* :mod:`~acmpc_lib.course.mathml` and :mod:`~acmpc_lib.course.book` - ``acmpc book``.
"""
