"""Exercise checks: one module per chapter (``ch01`` ... ``ch10``).

A check is a plain function that a student calls from the notebook. It never raises on an
unsolved exercise: it returns an :class:`ExerciseFeedback` whose ``message`` says in plain
words whether the answer is right, or what is off and a hint. ``print(feedback)`` shows it.

Machine-readable verdicts (for ``acmpc grade``): displaying a feedback also publishes the
JSON mime type :data:`FEEDBACK_MIME` next to markdown and plain text. Because many chapters
``print`` their feedback instead of displaying it, a feedback additionally publishes that JSON
bundle (and only it) when it is created inside a kernel whose environment has
``ACMPC_GRADING=1``; the grader sets that variable, a student's JupyterLab does not.

The grader does not believe those verdicts: a student's kernel can publish any JSON it likes.
A check decorated with :func:`handover` adds the data it was called with (plain JSON, see
:func:`encode_answer`) to its feedback's ``answer``; the grader decodes that payload in its own
process and runs the course's own check on it (``acmpc_lib.course.grade``). The decorated
check gives the student exactly the feedback it gave before. Library objects travel by their
parameters (a problem, a task) or their values (a cost-to-go, a QP), and what is computed from
them (a plan, a trajectory) is computed again by the grader: see
:mod:`acmpc_lib.exercises.objects`. A check whose input is a student's *function* is split
with :func:`judged_by`: the kernel calls the function on the check's own inputs and hands over
the values, the grader runs the pure judgement on them.

Hidden inputs: fixed inputs are constants of this library, which a student can read and
answer by a table. The grader therefore draws a fresh secret seed per submission and passes it
to the grading kernel in :data:`GRADER_SEED_ENV`; a check split with
``judged_by(judge, seeded=True)`` reads it with :func:`grader_seed` and, in a grading kernel
only, also calls the student's function at inputs drawn from that seed (a ``draw_...``
function of its chapter's module) and hands the seed over with the values. The grader's judge
draws those inputs again from the seed *it* chose, never from the payload's claim.
"""

from __future__ import annotations

import contextvars
import functools
import inspect
import math
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

#: the mime type of a verdict in a notebook output: ``{"exercise", "id", "solved", "message"}``
FEEDBACK_MIME = "application/vnd.acmpc.exercise+json"
#: environment variable set by the grader's kernels: every feedback publishes its JSON bundle
GRADING_ENV = "ACMPC_GRADING"
#: environment variable of a grading kernel: the grader's secret seed of this submission (a
#: decimal integer), from which the checks on a student's function draw their hidden inputs
GRADER_SEED_ENV = "ACMPC_GRADER_SEED"


def grader_seed() -> int | None:
    """The grader's seed of this submission when running in a grading kernel (both
    :data:`GRADING_ENV` ``= "1"`` and :data:`GRADER_SEED_ENV` set), else ``None`` (a student's
    JupyterLab: the checks use their fixed inputs only). A seed that is not a non-negative
    decimal integer also gives ``None``: the grader, which knows the seed it chose, then grades
    the answer as computed for other inputs."""
    raw = os.environ.get(GRADER_SEED_ENV, "")
    if os.environ.get(GRADING_ENV) != "1" or not raw.isdigit() or not raw.isascii():
        return None
    return int(raw)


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
    #: the JSON payload of the call that produced this feedback (:func:`handover`), or None
    answer: dict | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if os.environ.get(GRADING_ENV) == "1" and not _IN_HANDOVER.get():
            _publish_for_grader(self)

    def __str__(self) -> str:
        return f"[Exercise {self.exercise}] {self.message}"

    def as_json(self) -> dict[str, Any]:
        """The JSON payload of :data:`FEEDBACK_MIME`."""
        out = {"exercise": self.exercise, "id": exercise_id(self.exercise),
               "solved": bool(self.solved), "message": self.message}
        if self.answer is not None:
            out["answer"] = self.answer
        return out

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


# --- the answer hand-over: plain JSON, decoded by the grader in its own process -------------

#: True while a :func:`handover` check runs: the feedbacks it builds are not published, the
#: one it returns is (with its ``answer``)
_IN_HANDOVER: contextvars.ContextVar[bool] = contextvars.ContextVar("acmpc_handover",
                                                                      default=False)
#: decoding limits: nesting depth, numbers and characters in one payload
MAX_DEPTH, MAX_ITEMS, MAX_CHARS = 16, 200_000, 100_000


class AnswerEncodingError(ValueError):
    """A value with no plain-JSON form (the check's input cannot be handed to the grader),
    or a payload that is not one :func:`encode_answer` could have written."""


def encode_answer(value: Any) -> Any:
    """``value`` as plain JSON: ``None``, booleans, numbers, strings and lists stay as they
    are; a non-finite float becomes ``{"$float": "nan" | "inf" | "-inf"}``, a tuple
    ``{"$tuple": [...]}``, a ``range`` ``{"$range": [start, stop, step]}``, a numpy array
    ``{"$array": nested list, "dtype": kind}``, a mapping ``{"$dict": [[key, value], ...]}``
    (keys: strings or numbers) and a library object of :mod:`acmpc_lib.exercises.objects`
    ``{"$object": name, "fields": {...}}``. Anything else (other objects, functions) raises
    :class:`AnswerEncodingError`."""
    import numpy as np

    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.generic) and not isinstance(value, np.complexfloating):
        return encode_answer(value.item())
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return value if math.isfinite(value) else {"$float": str(value)}
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biuf":
            raise AnswerEncodingError(f"an array of dtype {value.dtype} has no JSON form")
        kind = {"b": "bool", "i": "int", "u": "int", "f": "float"}[value.dtype.kind]
        data = value.astype(float).tolist() if kind == "float" else value.tolist()
        return {"$array": _finite(data), "dtype": kind}
    if isinstance(value, range):
        return {"$range": [value.start, value.stop, value.step]}
    if isinstance(value, tuple):
        return {"$tuple": [encode_answer(v) for v in value]}
    if isinstance(value, list):
        return [encode_answer(v) for v in value]
    if isinstance(value, dict):
        if not all(isinstance(k, (str, int, float)) for k in value):
            raise AnswerEncodingError("a mapping whose keys are not strings or numbers")
        return {"$dict": [[encode_answer(k), encode_answer(v)] for k, v in value.items()]}
    for name, (cls, fields, _) in _answer_types().items():
        if isinstance(value, cls):
            try:
                described = fields(value)
            except (ValueError, TypeError, AttributeError) as exc:
                raise AnswerEncodingError(f"this {name} has no plain-data form: {exc}"
                                          ) from None
            return {"$object": name, "fields": {k: encode_answer(v)
                                                 for k, v in described.items()}}
    raise AnswerEncodingError(f"a {type(value).__name__} has no JSON form")


def _answer_types() -> dict[str, tuple[type, Callable[[Any], dict], Callable[..., Any]]]:
    """The library objects an answer may contain: name -> (class, its fields, its
    constructor from those fields); see :func:`acmpc_lib.exercises.objects.answer_types`."""
    from acmpc_lib.exercises.objects import answer_types

    return answer_types()


def _finite(data: Any) -> Any:
    if isinstance(data, list):
        return [_finite(d) for d in data]
    if isinstance(data, float) and not math.isfinite(data):
        return {"$float": str(data)}
    return data


def decode_answer(data: Any) -> Any:
    """The value :func:`encode_answer` encoded; anything else (unknown forms, too deep, too
    many items) raises :class:`AnswerEncodingError`. Only builds numbers, strings, lists,
    tuples, ranges, dicts, numpy arrays and the library objects of
    :mod:`acmpc_lib.exercises.objects` (with the library's own constructors): a payload can
    carry data, never code. Within one call, equal object descriptions decode to one object
    (a plan and the problem handed over next to it are the same problem, as in the kernel)."""
    import json

    import numpy as np

    budget = [MAX_ITEMS]
    built: dict[str, Any] = {}

    def walk(d: Any, depth: int) -> Any:
        budget[0] -= 1
        if budget[0] < 0 or depth > MAX_DEPTH:
            raise AnswerEncodingError("the answer payload is too large or too deeply nested")
        if d is None or isinstance(d, (bool, int)):
            return d
        if isinstance(d, float):
            return d
        if isinstance(d, str):
            if len(d) > MAX_CHARS:
                raise AnswerEncodingError("a string in the answer payload is too long")
            return d
        if isinstance(d, list):
            return [walk(v, depth + 1) for v in d]
        if isinstance(d, dict) and set(d) == {"$float"} and d["$float"] in ("nan", "inf",
                                                                             "-inf"):
            return float(d["$float"])
        if isinstance(d, dict) and set(d) == {"$tuple"} and isinstance(d["$tuple"], list):
            return tuple(walk(v, depth + 1) for v in d["$tuple"])
        if isinstance(d, dict) and set(d) == {"$dict"} and isinstance(d["$dict"], list):
            pairs = [walk(p, depth + 1) for p in d["$dict"]]
            if not all(isinstance(p, list) and len(p) == 2 and isinstance(p[0], (str, int, float))
                       for p in pairs):
                raise AnswerEncodingError("a $dict entry is not a [key, value] pair")
            return {k: v for k, v in pairs}
        if isinstance(d, dict) and set(d) == {"$range"} and isinstance(d["$range"], list) \
                and len(d["$range"]) == 3 and all(type(v) is int for v in d["$range"]):
            try:
                return range(*d["$range"])
            except ValueError as exc:
                raise AnswerEncodingError(f"a bad $range: {exc}") from None
        if isinstance(d, dict) and set(d) == {"$object", "fields"} and isinstance(
                d["fields"], dict) and d["$object"] in _answer_types():
            key = json.dumps(d, sort_keys=True)
            if key in built:
                return built[key]
            _, _, build = _answer_types()[d["$object"]]
            fields = {str(k): walk(v, depth + 1) for k, v in d["fields"].items()}
            try:
                built[key] = build(**fields)
            except Exception as exc:  # noqa: BLE001 - the class's own validation speaks
                raise AnswerEncodingError(f"a {d['$object']} with these fields cannot be "
                                          f"built: {type(exc).__name__}: {exc}") from None
            return built[key]
        if isinstance(d, dict) and set(d) == {"$array", "dtype"} and d["dtype"] in (
                "bool", "int", "float"):
            values = walk(d["$array"], depth + 1)
            try:
                return np.array(values, dtype={"bool": bool, "int": np.int64,
                                               "float": float}[d["dtype"]])
            except (TypeError, ValueError, OverflowError) as exc:
                raise AnswerEncodingError(f"a ragged or mistyped $array: {exc}") from None
        raise AnswerEncodingError(f"unknown form in the answer payload: {str(d)[:80]}")

    return walk(data, 0)


def handover(check: Callable[..., ExerciseFeedback]) -> Callable[..., ExerciseFeedback]:
    """Decorate a check whose inputs are plain data: the returned feedback carries
    ``answer = {"check": name, "args": [...], "kwargs": {...}}`` (see :func:`encode_answer`),
    or ``{"check": name, "unencodable": why}`` when an input has no JSON form. The verdict
    and message the student sees do not change. ``check.__wrapped__`` is the bare check,
    which the grader runs on the decoded payload."""
    signature = inspect.signature(check)

    @functools.wraps(check)
    def wrapper(*args: Any, **kwargs: Any) -> ExerciseFeedback:
        token = _IN_HANDOVER.set(True)
        try:
            feedback = check(*args, **kwargs)
        finally:
            _IN_HANDOVER.reset(token)
        try:
            signature.bind(*args, **kwargs)
            answer: dict = {"check": check.__name__,
                            "args": [encode_answer(a) for a in args],
                            "kwargs": {k: encode_answer(v) for k, v in kwargs.items()}}
        except (AnswerEncodingError, TypeError, RecursionError) as exc:
            answer = {"check": check.__name__, "unencodable": str(exc)[:200]}
        return replace(feedback, answer=answer)

    wrapper.handover = True  # type: ignore[attr-defined]
    return wrapper


def judged_by(judge: Callable[..., ExerciseFeedback], *, seeded: bool = False
              ) -> Callable[[Callable[..., dict]], Callable[..., ExerciseFeedback]]:
    """Split a check into the part that runs in the student's kernel and a pure judgement.

    Decorate ``collect(*args, **kwargs) -> dict``: it calls what the student wrote (a
    function) on the check's own inputs, catches its errors, and returns plain data (see
    :func:`encode_answer`), the keyword arguments of ``judge(**data) -> ExerciseFeedback``.
    The decorated check returns ``judge(**data)`` with ``answer = {"check": name, "args": [],
    "kwargs": data}``; the grader runs its own ``check.judge`` on the decoded ``data``, so the
    student and the grader see the same verdict. ``judge`` must decide everything that counts
    (``collect`` only gathers values: whatever it returns is taken as the student's answer).

    ``seeded``: the check also evaluates the student's function at hidden inputs drawn from
    :func:`grader_seed`; ``collect`` returns the seed it used as ``data["seed"]`` (``None``
    outside grading) and ``judge(..., seed=...)`` draws the same inputs again. The grader
    grades a payload whose seed is not the one it chose as not yet, and otherwise calls
    ``judge`` with its own seed (``check.seeded`` is ``True``).
    """
    def decorate(collect: Callable[..., dict]) -> Callable[..., ExerciseFeedback]:
        @functools.wraps(collect)
        def check(*args: Any, **kwargs: Any) -> ExerciseFeedback:
            token = _IN_HANDOVER.set(True)
            try:
                data = collect(*args, **kwargs)
                feedback = judge(**data)
            finally:
                _IN_HANDOVER.reset(token)
            try:
                answer: dict = {"check": collect.__name__, "args": [],
                                "kwargs": {k: encode_answer(v) for k, v in data.items()}}
            except (AnswerEncodingError, RecursionError) as exc:
                answer = {"check": collect.__name__, "unencodable": str(exc)[:200]}
            return replace(feedback, answer=answer)

        check.handover = True  # type: ignore[attr-defined]
        check.judge = judge  # type: ignore[attr-defined]
        check.seeded = seeded  # type: ignore[attr-defined]
        return check

    return decorate


def evaluate_student(fn: Callable[..., Any], inputs: list[tuple]) -> list[dict[str, Any]]:
    """``fn(*args)`` for every ``args`` of ``inputs`` (a student's function at the check's own
    fixed inputs), each as a plain-JSON record: ``{"returned": value}`` (``value`` as
    :func:`encode_answer` accepts it), ``{"unencodable": what}`` for a value with no plain
    form (``what``: its type), ``{"raised": "TypeError: ..."}`` when the call raised. Never
    raises."""
    records: list[dict[str, Any]] = []
    for args in inputs:
        try:
            got = fn(*args)
        except Exception as exc:  # noqa: BLE001 - a student's function may raise anything
            records.append({"raised": f"{type(exc).__name__}: {exc}"[:200]})
            continue
        try:
            encode_answer(got)
        except (AnswerEncodingError, RecursionError):
            dtype = getattr(got, "dtype", None)
            records.append({"unencodable": f"an array of dtype {dtype}" if dtype is not None
                            else f"an instance of {type(got).__name__}"})
            continue
        records.append({"returned": got})
    return records
