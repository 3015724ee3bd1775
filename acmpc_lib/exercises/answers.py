"""Parsing and validating students' answers for the exercise checks.

A student types an answer into a notebook cell: a number, a horizon, a matrix, a dict of
settings. It may be a Python ``int``, a ``float`` equal to an integer, a numpy scalar, a
0-d array, or something malformed (a string, a list, ``NaN``). The functions here turn every
*correct form* into one canonical Python value and turn every malformed one into an
:class:`AnswerError` whose message names the problem in words and whose hint says how to
write the answer, so that a check never surfaces a raw ``TypeError``.

Usage inside a check::

    try:
        H = parse_integer(H, "H", low=1, high=50)
    except AnswerError as err:
        return err.feedback(ex)
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

from acmpc_lib.exercises import ExerciseFeedback, not_yet

__all__ = ["AnswerError", "describe", "parse_number", "parse_integer", "parse_array",
           "parse_choice", "parse_mapping", "require_type"]


class AnswerError(ValueError):
    """A student's answer is malformed or out of range.

    Attributes
    ----------
    message: what is wrong, in words (ends with a full stop).
    hint: how to write an answer of the right form (never the answer itself).
    """

    def __init__(self, message: str, hint: str) -> None:
        super().__init__(message)
        self.message = message
        self.hint = hint

    def feedback(self, exercise: str) -> ExerciseFeedback:
        """The "not yet solved" feedback of ``exercise`` for this malformed answer."""
        return not_yet(exercise, self.message, self.hint)


def call_student(fn: Any, args: tuple, *, call: str, stub: str, returns: str,
                 default_hint: str) -> Any:
    """``fn(*args)`` for a function the student wrote, as an answer.

    call: how this call reads in messages (``"predict(10)"``); stub: how the function reads
    (``"predict(H)"``); returns: what a well-formed answer returns (the hint when the call
    raises); default_hint: the hint when it returns ``None`` (the unedited stub). Raises
    :class:`AnswerError` in both cases.
    """
    try:
        got = fn(*args)
    except Exception as exc:  # noqa: BLE001 - a student's formula may raise anything
        raise AnswerError(f"{call} raised {type(exc).__name__}: {exc}.",
                          f"return {returns}.") from None
    if got is None:
        raise AnswerError(f"{stub} returns None (the default).", default_hint)
    return got


def describe(value: Any, limit: int = 60) -> str:
    """A short readable description of ``value`` for messages (type and a clipped repr)."""
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape}"
    text = repr(value)
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    kind = type(value).__name__
    if isinstance(value, str):
        return f"the string {text}"
    if isinstance(value, (list, tuple)):
        return f"a {kind} of length {len(value)}"
    return f"{text} ({kind})" if kind not in ("int", "float") else text


def _scalar(value: Any, name: str, unit: str) -> float:
    if isinstance(value, (bool, np.bool_)):
        raise AnswerError(f"{name} = {value!r} is a truth value, not a number{unit}.",
                          f"write {name} as a number.")
    if isinstance(value, str):
        raise AnswerError(f"{name} is {describe(value)}, not a number{unit}.",
                          f"write {name} without quotes, as a number.")
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, (np.ndarray, list, tuple, Mapping)):
        raise AnswerError(f"{name} is {describe(value)}; one number{unit} is expected.",
                          f"write {name} as a single number, not a collection.")
    if value is None:
        raise AnswerError(f"{name} is still None: no answer yet.",
                          f"replace None by your value of {name}.")
    if not isinstance(value, numbers.Real):
        raise AnswerError(f"{name} is {describe(value)}, not a number{unit}.",
                          f"write {name} as a number.")
    return float(value)


def parse_number(value: Any, name: str, *, low: float | None = None,
                 high: float | None = None, low_open: bool = False,
                 high_open: bool = False, unit: str = "", why: str = "") -> float:
    """``value`` as a finite ``float`` in ``[low, high]`` (open ends with ``*_open``).

    Accepts Python and numpy reals and 0-d arrays. ``unit`` (e.g. ``" [N]"``) and ``why``
    (a sentence on the range) go into the message.
    """
    x = _scalar(value, name, unit)
    if not np.isfinite(x):
        raise AnswerError(f"{name} = {x} is not a finite number{unit}.",
                          f"write {name} as a finite number.")
    too_low = low is not None and (x <= low if low_open else x < low)
    too_high = high is not None and (x >= high if high_open else x > high)
    if too_low or too_high:
        lo = "" if low is None else ("(" if low_open else "[") + f"{low:g}"
        hi = "" if high is None else f"{high:g}" + (")" if high_open else "]")
        rng = (f"in {lo}, {hi}" if low is not None and high is not None else
               (f"{'>' if low_open else '>='} {low:g}" if low is not None else
                f"{'<' if high_open else '<='} {high:g}"))
        raise AnswerError(f"{name} = {x:g}{unit} is out of range: it must be {rng}."
                          + (f" {why[0].upper() + why[1:]}" if why else ""),
                          f"choose {name} {rng}.")
    return x


def parse_integer(value: Any, name: str, *, low: int | None = None,
                  high: int | None = None, unit: str = "", why: str = "") -> int:
    """``value`` as an ``int`` in ``[low, high]``; floats equal to integers are accepted
    (``10.0``, ``np.int64(10)``, ``np.float32(10)``), ``10.5`` and ``True`` are not."""
    x = _scalar(value, name, unit)
    if not np.isfinite(x):
        raise AnswerError(f"{name} = {x} is not a finite number{unit}.",
                          f"{name} counts something: write it as a whole number.")
    if x != round(x):
        raise AnswerError(f"{name} = {x:g} is not a whole number{unit}.",
                          f"{name} counts something: write it as a whole number.")
    parse_number(x, name, low=low, high=high, unit=unit, why=why)
    return int(round(x))


def parse_array(value: Any, name: str, shape: tuple[int, ...], *, unit: str = "") -> np.ndarray:
    """``value`` as a finite float array of ``shape``; names the shape or the first
    non-finite entry when it is not."""
    if isinstance(value, str):
        raise AnswerError(f"{name} is {describe(value)}, not an array of numbers.",
                          f"build {name} with numpy (np.array([...])).")
    if value is None:
        raise AnswerError(f"{name} is still None: no answer yet.",
                          f"replace None by your {name}.")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise AnswerError(f"{name} is {describe(value)}, which numpy cannot read as an "
                          "array of numbers.", f"build {name} with numpy (np.array([...])).") \
            from None
    if arr.shape != tuple(shape):
        def text(sh: tuple[int, ...]) -> str:
            if len(sh) == 0:
                return "a single number"
            if len(sh) == 1:
                return f"{sh[0]} entries"
            return "shape " + "x".join(str(s) for s in sh)
        raise AnswerError(f"{name} must have {text(tuple(shape))}, but it has "
                          f"{text(arr.shape)}.",
                          f"{name} is an array{unit} with {text(tuple(shape))}.")
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        where = tuple(int(i) for i in bad[0])
        raise AnswerError(f"{name} has a non-finite entry ({arr[where]} at index "
                          f"{where if len(where) > 1 else where[0]}).",
                          f"every entry of {name} must be a finite number; check the "
                          "computation that produced it.")
    return arr


def parse_choice(value: Any, name: str, choices: tuple[str, ...]) -> str:
    """``value`` as one of the strings ``choices`` (case and surrounding blanks ignored)."""
    if not isinstance(value, str) or value.strip().lower() not in choices:
        raise AnswerError(f"{name} = {describe(value)} is not one of {list(choices)}.",
                          f"set {name} to one of {list(choices)}.")
    return value.strip().lower()


def parse_mapping(value: Any, name: str) -> dict:
    """``value`` as a plain ``dict`` (any mapping is accepted)."""
    if not isinstance(value, Mapping):
        raise AnswerError(f"{name} is {describe(value)}, not a dict.",
                          f"write {name} as a dict, e.g. {{'option': value}}.")
    return dict(value)


def require_type(value: Any, name: str, kind: type | tuple[type, ...], made_by: str) -> Any:
    """``value`` if it is an instance of ``kind``; otherwise an :class:`AnswerError` that says
    which object is expected and which function makes it (``made_by``)."""
    if not isinstance(value, kind):
        kinds = kind if isinstance(kind, tuple) else (kind,)
        want = " or ".join(k.__name__ for k in kinds)
        raise AnswerError(f"{name} is {describe(value)}, not a {want}.",
                          f"pass the {want} that {made_by} returns.")
    return value


def recorded_value(record: Any, *, call: str, stub: str, returns: str,
                   default_hint: str) -> Any:
    """The value a student's function returned, from its
    :func:`~acmpc_lib.exercises.evaluate_student` record (as the grader decodes it), with
    :func:`call_student`'s messages: raises :class:`AnswerError` when the call raised, returned
    ``None`` (the unedited stub) or something with no plain-data form."""
    if not isinstance(record, Mapping) or len(record) != 1 or not set(record) & {
            "returned", "raised", "unencodable"}:
        raise AnswerError(f"the result of {call} is missing from the check's data.",
                          "run the check cell again, unchanged.")
    if "raised" in record:
        raise AnswerError(f"{call} raised {record['raised']}.", f"return {returns}.")
    if "unencodable" in record:
        raise AnswerError(f"{call} returns {record['unencodable']}: not {returns}.",
                          f"return {returns}.")
    if record["returned"] is None:
        raise AnswerError(f"{stub} returns None (the default).", default_hint)
    return record["returned"]
