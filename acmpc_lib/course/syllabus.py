"""What the course website says about the course as a whole: its title and the citation.

Each chapter's learning objectives come from the chapter itself (the list under "After this
chapter you can" in its first cell, :func:`acmpc_lib.course.chapters.learning_objectives`).
"""

from __future__ import annotations

TITLE = "Approximate constrained MPC of compliant motion: the course"

CITATION = ("Approximate constrained model predictive control of compliant motion involving "
            "contact. Master thesis.")

#: The thesis sections (and figures) each chapter follows, by chapter number; the README's
#: chapter table lists the same (``tests/course/test_syllabus.py`` keeps the two equal).
THESIS_SECTIONS: dict[str, str] = {
    "01": "3.1, 3.1.1, 4.2",
    "02": "4.2, (4.3)-(4.4), (5.2)",
    "03": "5.1, Fig 5.1",
    "04": "5.2.1, 3.1.1, Fig 5.2",
    "05": "4.1, 4.3, 5.2.2, Fig 5.3",
    "06": "5.1, 5.2.3, Figs 5.4-5.5",
    "07": "5.2.4, Figs 5.6-5.9, Table 5.1",
    "08": "abstract, 4.2, 4.4",
    "09": "6.2",
    "10": "4.1, 5.2.1",
    "11": "3.2, 4.1, 5.2.4, 6.3",
    "12": "(5.5), 4.1, 5.2.4, Table 5.1",
}
