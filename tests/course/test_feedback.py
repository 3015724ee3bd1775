"""Machine-readable exercise feedback: the JSON mime bundle and the grading-mode publication."""

from __future__ import annotations

from acmpc_lib import exercises
from acmpc_lib.exercises import FEEDBACK_MIME, correct, exercise_id, not_yet


def test_mimebundle_carries_the_verdict_next_to_text():
    fb = not_yet("7.1 compliant horizon", "H = 2 is too stiff.", "try a longer horizon.")
    bundle = fb._repr_mimebundle_()
    assert bundle["text/plain"] == str(fb)
    assert bundle["text/markdown"] == fb._repr_markdown_()
    assert bundle[FEEDBACK_MIME] == {"exercise": "7.1 compliant horizon", "id": "7.1",
                                     "solved": False, "message": fb.message}
    assert correct("10.2 OSQP accuracy", "ok").as_json()["solved"] is True


def test_exercise_id():
    assert exercise_id("10.1 size of the step QP") == "10.1"
    assert exercise_id("  4.2 stiffness") == "4.2"
    assert exercise_id("bonus") == "bonus"


def test_grading_mode_publishes_only_inside_ipython(monkeypatch):
    published = []
    monkeypatch.setattr(exercises, "_publish_for_grader", published.append)
    correct("1.1 jerk penalty", "fine")
    assert published == []
    monkeypatch.setenv(exercises.GRADING_ENV, "1")
    fb = correct("1.1 jerk penalty", "fine")
    assert published == [fb]


def test_publish_without_ipython_is_a_no_op(monkeypatch):
    monkeypatch.setenv(exercises.GRADING_ENV, "1")
    assert not_yet("1.2 velocity penalty", "no", "yes").solved is False
