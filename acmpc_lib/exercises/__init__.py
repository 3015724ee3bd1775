"""Exercise checks: one module per chapter (``ch01`` ... ``ch10``).

A check is a plain function that a student calls from the notebook. It never raises on an
unsolved exercise: it returns an :class:`ExerciseFeedback` whose ``message`` says in plain
words whether the answer is right, or what is off and a hint. ``print(feedback)`` shows it.
"""

from __future__ import annotations

from dataclasses import dataclass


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

    def __str__(self) -> str:
        return f"[Exercise {self.exercise}] {self.message}"

    def _repr_markdown_(self) -> str:
        icon = "✅" if self.solved else "⏳"
        return f"{icon} **Exercise {self.exercise}**: {self.message}"


def correct(exercise: str, message: str) -> ExerciseFeedback:
    """Feedback for a solved exercise."""
    return ExerciseFeedback(exercise, True, f"Correct. {message}")


def not_yet(exercise: str, message: str, hint: str) -> ExerciseFeedback:
    """Feedback for an unsolved (or wrongly solved) exercise, with a hint."""
    return ExerciseFeedback(exercise, False, f"Not yet solved: {message} Hint: {hint}")
