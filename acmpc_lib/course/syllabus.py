"""What the course website says about the course as a whole: its title and the citation.

Each chapter's learning objectives come from the chapter itself (the list under "After this
chapter you can" in its first cell, :func:`acmpc_lib.course.chapters.learning_objectives`).
"""

from __future__ import annotations

TITLE = "Approximate constrained MPC of compliant motion: the course"

CITATION = ("Approximate constrained model predictive control of compliant motion involving "
            "contact. Master thesis.")
