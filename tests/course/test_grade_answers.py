"""The answer hand-over between a student's kernel and the grader: plain JSON both ways,
nothing else decodes, and a decorated check gives the student the same feedback."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from acmpc_lib.exercises import (
    MAX_DEPTH,
    AnswerEncodingError,
    correct,
    decode_answer,
    encode_answer,
    handover,
    not_yet,
)
from acmpc_lib.exercises.ch07 import check_soft_pid


def roundtrip(value):
    return decode_answer(json.loads(json.dumps(encode_answer(value), allow_nan=False)))


def test_plain_values_survive_the_trip():
    value = {"H": 8, "omega": 7.5, "name": "arm", "ok": True, "none": None,
             "pair": (1, 2.5), 3: [1, float("inf")], "K": np.array([[1.0, 2.0], [3, np.nan]]),
             "n": np.int64(4)}
    back = roundtrip(value)
    assert back["H"] == 8 and back["omega"] == 7.5 and back["pair"] == (1, 2.5)
    assert back[3][1] == math.inf and back["n"] == 4 and isinstance(back["n"], int)
    assert back["K"].dtype == float and back["K"][0, 1] == 2.0 and np.isnan(back["K"][1, 1])


@pytest.mark.parametrize("value", [lambda x: x, object(), np.array([1j]), {(1, 2): 3}])
def test_objects_have_no_json_form(value):
    with pytest.raises(AnswerEncodingError):
        encode_answer(value)


@pytest.mark.parametrize("payload", [
    {"__reduce__": "os.system"}, {"$array": [[1], [1, 2]], "dtype": "float"},
    {"$array": [1], "dtype": "object"}, {"$dict": [[[1], 2]]}, {"$float": "1e999"},
    {"$array": [10 ** 30], "dtype": "int"}])
def test_only_the_encoder_s_forms_decode(payload):
    with pytest.raises(AnswerEncodingError):
        decode_answer(payload)


def test_deep_or_huge_payloads_are_refused():
    deep: list = []
    for _ in range(MAX_DEPTH + 2):
        deep = [deep]
    with pytest.raises(AnswerEncodingError, match="too large or too deeply nested"):
        decode_answer(deep)
    with pytest.raises(AnswerEncodingError):
        decode_answer(list(range(300_000)))


def test_a_decorated_check_gives_the_same_feedback_and_carries_its_answer():
    def check(x, *, y=0):
        return correct("9.9 demo", "fine.") if x == 1 else not_yet("9.9 demo", "no.", "hint.")

    fb = handover(check)(1, y=np.float64(2.0))
    assert fb == check(1) and fb.message == "Correct. fine."
    assert fb.as_json()["answer"] == {"check": "check", "args": [1], "kwargs": {"y": 2.0}}
    odd = handover(check)(object())
    assert odd.solved is False and "has no JSON form" in odd.answer["unencodable"]
    assert check_soft_pid.__wrapped__.__name__ == "check_soft_pid"


def test_an_arm_and_a_table_travel_as_their_parameters_only():
    """A subclass with a forged model arrives as the library's own arm."""
    from acmpc_lib.arm.contact import TableContact
    from acmpc_lib.arm.robot import ArmParameters, TwoLinkArm

    class Weightless(TwoLinkArm):
        def gravity_torque(self, q):
            return np.zeros(2)

    arm, table = roundtrip([Weightless(ArmParameters(m_ee=7.0)), TableContact(stiffness=1e4)])
    assert type(arm) is TwoLinkArm and arm.params.m_ee == 7.0
    assert table == TableContact(stiffness=1e4)
    with pytest.raises(AnswerEncodingError, match="cannot be built"):
        decode_answer({"$object": "TableContact", "fields": {"stiffness": -1.0}})
    with pytest.raises(AnswerEncodingError, match="unknown form"):
        decode_answer({"$object": "os.system", "fields": {}})
