"""Studies that run the pipeline end to end and measure it (thesis 5.1-5.2.4, 6.2).

Import the module you need, e.g. ``from acmpc_lib.studies import scenarios``:

* :mod:`~acmpc_lib.studies.shooting`: forward shooting (5.3) with the ACMPC step.
* :mod:`~acmpc_lib.studies.shooting_task`: shooting on the sliding task vs the direct optimum.
* :mod:`~acmpc_lib.studies.scenarios`: the closed-loop runner and scenarios 1-4.
* :mod:`~acmpc_lib.studies.metrics`: task cost, compliance, contact statistics.
* :mod:`~acmpc_lib.studies.stiffness`: gains and stiffness along the plan (chapter 8).
* :mod:`~acmpc_lib.studies.sliding`: the table-offset study of the sliding extension.
* :mod:`~acmpc_lib.studies.wipe`: the UR5 wipes a table in the closed loop (chapter 12).

May import every lower stage (``arm`` ... ``controllers``); only ``plots``, ``exercises``,
``bench`` and ``cli`` import it.
"""
