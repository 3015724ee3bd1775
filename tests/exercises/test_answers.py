"""The answer parsers accept every correct form and name the problem of every malformed one."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.exercises.answers import (
    AnswerError,
    call_student,
    parse_array,
    parse_choice,
    parse_integer,
    parse_mapping,
    parse_number,
    require_type,
)


@pytest.mark.parametrize("value", [10, 10.0, np.int64(10), np.float32(10.0), np.array(10)])
def test_integer_accepts_every_form_of_ten(value):
    out = parse_integer(value, "H", low=1)
    assert out == 10 and type(out) is int


@pytest.mark.parametrize("value, words", [
    (10.5, "not a whole number"), ("5", "string"), (True, "truth value"),
    (np.nan, "not a finite"), (np.array([1, 2]), "array of shape (2,)"), (None, "None"),
    (0, "out of range"), ([3], "list of length 1"),
])
def test_integer_names_the_problem(value, words):
    with pytest.raises(AnswerError) as info:
        parse_integer(value, "H", low=1, high=20)
    assert words in info.value.message and "H" in info.value.message
    fb = info.value.feedback("x.y")
    assert not fb.solved and "Hint:" in fb.message


def test_number_ranges_and_forms():
    assert parse_number(np.float64(2.5), "nu", low=0.0, low_open=True) == 2.5
    with pytest.raises(AnswerError, match="must be > 0"):
        parse_number(0.0, "nu", low=0.0, low_open=True)
    with pytest.raises(AnswerError, match=r"in \[1, 10\]"):
        parse_number(11, "nu", low=1, high=10)
    with pytest.raises(AnswerError, match="not a finite"):
        parse_number(np.inf, "nu")


def test_array_shape_and_non_finite_entries():
    assert parse_array([[1, 2], [3, 4]], "K", (2, 2)).shape == (2, 2)
    with pytest.raises(AnswerError, match=r"nan at index \(1, 0\)"):
        parse_array([[1, 2], [np.nan, 4]], "K", (2, 2))
    with pytest.raises(AnswerError, match="must have shape 2x2, but it has shape 3x3"):
        parse_array(np.eye(3), "K", (2, 2))
    with pytest.raises(AnswerError, match="string"):
        parse_array("[[1, 2], [3, 4]]", "K", (2, 2))
    with pytest.raises(AnswerError, match="numpy cannot read"):
        parse_array([[1, 2], [3]], "K", (2, 2))


def test_choice_mapping_and_type():
    assert parse_choice(" Exact ", "mode", ("fixed", "exact")) == "exact"
    with pytest.raises(AnswerError, match="not one of"):
        parse_choice("exakt", "mode", ("fixed", "exact"))
    assert parse_mapping({"a": 1}, "s") == {"a": 1}
    with pytest.raises(AnswerError, match="not a dict"):
        parse_mapping([("a", 1)], "s")
    with pytest.raises(AnswerError, match="not a int"):
        require_type("x", "thing", int, "int()")


def test_call_student_returns_the_answer_and_names_a_raise_or_the_stub():
    kw = dict(call="f(2)", stub="f(H)", returns="a number", default_hint="count the steps.")
    assert call_student(lambda h: 3 * h, (2,), **kw) == 6
    with pytest.raises(AnswerError) as raised:
        call_student(lambda h: 1 / 0, (2,), **kw)
    assert raised.value.message == "f(2) raised ZeroDivisionError: division by zero."
    assert raised.value.hint == "return a number."
    with pytest.raises(AnswerError) as stub:
        call_student(lambda h: None, (2,), **kw)
    assert stub.value.message == "f(H) returns None (the default)."
    assert stub.value.hint == "count the steps."
