"""Exercise checks: one module per chapter (``ch01`` ... ``ch10``).

A check is a plain function that a student calls from the notebook. It never raises on an
unsolved exercise: it returns an :class:`ExerciseFeedback` whose ``message`` says in plain
words whether the answer is right, or what is off and a hint. ``print(feedback)`` shows it.

Machine-readable verdicts (for ``acmpc grade``): displaying a feedback also publishes the
JSON mime type :data:`FEEDBACK_MIME` next to markdown and plain text. Because many chapters
``print`` their feedback instead of displaying it, a feedback additionally publishes that JSON
bundle (and only it) when it is created inside a kernel whose environment has
``ACMPC_GRADING=1``; the grader sets that variable, a student's JupyterLab does not.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from typing import Any

#: the mime type of a verdict in a notebook output: ``{"exercise", "id", "solved", "message"}``
FEEDBACK_MIME = "application/vnd.acmpc.exercise+json"
#: environment variable set by the grader's kernels: every feedback publishes its JSON bundle
GRADING_ENV = "ACMPC_GRADING"


def exercise_id(exercise: str) -> str:
    """The number of an exercise label, e.g. ``"7.1"`` for ``"7.1 compliant horizon"``.

    Labels without a leading ``N.M`` number are returned unchanged (stripped).
    """
    m = re.match(r"\s*(\d+\.\d+)", exercise)
    return m.group(1) if m else exercise.strip()


@dataclass(frozen=True)
class ExerciseFeedback:
    """The answer of an exercise check.

    Attributes
    ----------
    exercise: e.g. ``"1.1 jerk penalty"``.
    solved: ``True`` when the student's edit does what the exercise asks.
    message: plain-words verdict: "Correct: ..." or "Not yet solved: ... Hint: ...".
    """

    exercise: str
    solved: bool
    message: str

    def __post_init__(self) -> None:
        if os.environ.get(GRADING_ENV) == "1":
            _publish_for_grader(self)

    def __str__(self) -> str:
        return f"[Exercise {self.exercise}] {self.message}"

    def as_json(self) -> dict[str, Any]:
        """The JSON payload of :data:`FEEDBACK_MIME`."""
        return {"exercise": self.exercise, "id": exercise_id(self.exercise),
                "solved": bool(self.solved), "message": self.message}

    def _repr_markdown_(self) -> str:
        icon = "✅" if self.solved else "⏳"
        return f"{icon} **Exercise {self.exercise}**: {self.message}"

    def _repr_mimebundle_(self, include: Any = None, exclude: Any = None) -> dict[str, Any]:
        return {"text/plain": str(self), "text/markdown": self._repr_markdown_(),
                FEEDBACK_MIME: self.as_json()}


def _publish_for_grader(feedback: ExerciseFeedback) -> None:
    """Publish only the JSON verdict into the running cell's outputs (no-op outside IPython)."""
    try:
        from IPython import get_ipython
        from IPython.display import publish_display_data
    except ImportError:  # pragma: no cover - IPython is always installed with the course
        return
    if get_ipython() is None:
        return
    publish_display_data({FEEDBACK_MIME: feedback.as_json()},
                         metadata={FEEDBACK_MIME: {"source": "grading"}})


def correct(exercise: str, message: str) -> ExerciseFeedback:
    """Feedback for a solved exercise."""
    return ExerciseFeedback(exercise, True, f"Correct. {message}")


def not_yet(exercise: str, message: str, hint: str) -> ExerciseFeedback:
    """Feedback for an unsolved (or wrongly solved) exercise, with a hint."""
    return ExerciseFeedback(exercise, False, f"Not yet solved: {message} Hint: {hint}")
