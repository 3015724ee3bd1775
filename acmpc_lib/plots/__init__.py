"""Figures of each study (matplotlib); import the module you need.

* :mod:`~acmpc_lib.plots.task`: trajectory generation (Fig 5.3).
* :mod:`~acmpc_lib.plots.shooting`: forward shooting (Figs 5.4, 5.5).
* :mod:`~acmpc_lib.plots.closed_loop`: closed-loop results (Figs 5.6-5.9).
* :mod:`~acmpc_lib.plots.wipe`: arms with n joints and a 3-D contact point (chapter 12).

Imports the studies; only ``exercises``, ``bench`` and ``cli`` import it.
"""
