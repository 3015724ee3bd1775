"""Chapter 11 exercise checks: the correct answer, typical wrong ones and malformed returns for
each, and the hand-over by evaluations (the grader's judge decides on the returned values)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from acmpc_lib.course.grade import NOT_YET, SOLVED, _grader_verdict
from acmpc_lib.exercises import GRADER_SEED_ENV, GRADING_ENV
from acmpc_lib.exercises.ch11 import (
    CHECK_CONFIGURATIONS,
    CHECK_PAIRS,
    DRAW_BOX,
    DRAW_FAR,
    DRAW_MIN_QUAD,
    DRAW_NEAR,
    DRAW_ON_TABLE,
    check_dropped_curvature,
    check_second_order_distance,
    draw_configurations,
    draw_pairs,
)
from acmpc_lib.tasks.sliding import TaskConfig

TASK = TaskConfig()
ARM, Y0, XI = TASK.arm, TASK.table_height, TASK.xi


def _right(q):
    return 2 * XI * ARM.table_distance(q, Y0) * ARM.table_distance_hessian(q)


def _gn(q):
    g = ARM.table_distance_jacobian(q)
    return 2 * XI * np.outer(g, g)


def _fd_dropped(q, h=1e-5):
    """The dropped part another way: central differences of the cost's gradient, minus the
    Gauss-Newton part (a correct answer that is not the closed form)."""
    def grad(p):
        return 2 * XI * ARM.table_distance(p, Y0) * ARM.table_distance_jacobian(p)
    H = np.column_stack([(grad(q + h * e) - grad(q - h * e)) / (2 * h) for e in np.eye(2)])
    return 0.5 * (H + H.T) - _gn(q)


class Opaque:
    pass


@pytest.mark.parametrize(("answer", "solved", "words"), [
    (_right, True, "Correct"),
    (_fd_dropped, True, "Correct"),
    (lambda q: None, False, "None"),
    (lambda q: 0.5 * _right(q), False, "half"),
    (lambda q: -_right(q), False, "sign"),
    (_gn, False, "Gauss-Newton part"),
    (lambda q: _right(q) + _gn(q), False, "whole Hessian"),
    (lambda q: _right(q) + np.array([[0.0, 1e-3], [0.0, 0.0]]), False, "not symmetric"),
    (lambda q: np.zeros((2, 2)), False, "not the part"),
    (lambda q: np.zeros(3), False, "shape"),
    (lambda q: "the Hessian", False, "string"),
    (lambda q: np.full((2, 2), np.nan), False, "non-finite"),
    (lambda q: Opaque(), False, "instance of Opaque"),
    (lambda q: np.eye(2) * 1j, False, "complex"),
    (lambda q: 1 / 0, False, "ZeroDivisionError"),
])
def test_11_1(answer, solved, words):
    fb = check_dropped_curvature(answer)
    assert fb.solved is solved and words in fb.message


def _taylor(q_bar, q, half=0.5):
    d = q - q_bar
    return float(ARM.table_distance(q_bar, Y0) + ARM.table_distance_jacobian(q_bar) @ d
                 + half * d @ ARM.table_distance_hessian(q_bar) @ d)


@pytest.mark.parametrize(("answer", "solved", "words"), [
    (_taylor, True, "Correct"),
    (lambda b, q: np.float32(_taylor(b, q)), True, "Correct"),
    (lambda b, q: None, False, "None"),
    (lambda b, q: _taylor(b, q, half=1.0), False, "twice too large"),
    (lambda b, q: _taylor(b, q, half=-0.5), False, "wrong sign"),
    (lambda b, q: _taylor(b, q, half=0.0), False, "linear model"),
    (lambda b, q: float(ARM.table_distance(q, Y0)), False, "true distance"),
    (lambda b, q: _taylor(b, q, half=0.4), False, "not the second-order model"),
    (lambda b, q: "0.1", False, "string"),
    (lambda b, q: np.nan, False, "not a finite"),
    (lambda b, q: [1.0, 2.0], False, "one number"),
    (lambda b, q: b[5], False, "IndexError"),
])
def test_11_2(answer, solved, words):
    fb = check_second_order_distance(answer)
    assert fb.solved is solved and words in fb.message


@pytest.mark.parametrize("wrong", [lambda q: 1.25 * _right(q), lambda q: "x", lambda q: None])
def test_11_1_messages_never_carry_the_expected_matrix(wrong):
    msg = check_dropped_curvature(wrong).message
    for q in CHECK_CONFIGURATIONS:
        for value in _right(q).ravel():
            assert f"{value:.2e}" not in msg and f"{value:.3g}" not in msg
    assert "grad" not in msg and "D_c Hess" not in msg   # the hint points, it does not solve


def test_11_2_the_truth_is_not_the_second_order_model():
    # the check's far pair is where the two differ by more than the tolerance
    gaps = [abs(ARM.table_distance(q, Y0) - _taylor(qb, q)) / abs(_taylor(qb, q) - _taylor(
        qb, q, 0.0)) for qb, q in CHECK_PAIRS]
    assert max(gaps) > 0.1


@pytest.mark.parametrize(("check", "right", "wrong"), [
    (check_dropped_curvature, _right, lambda q: 0.5 * _right(q)),
    (check_second_order_distance, _taylor, lambda b, q: _taylor(b, q, 0.0))])
def test_the_grader_judges_the_handed_over_values(check, right, wrong):
    for fn, verdict in ((right, SOLVED), (wrong, NOT_YET)):
        fb = check(fn)
        answer = json.loads(json.dumps(fb.answer, allow_nan=False))   # what reaches the grader
        assert answer["check"] == check.__name__
        assert _grader_verdict(check, answer) == (verdict, fb.message)
    # the grader judges the values in the payload, whatever verdict came with them: the right
    # value at the first input and wrong ones after it do not pass
    right_ev = json.loads(json.dumps(check(right).answer))["kwargs"]["evaluations"]
    mixed = json.loads(json.dumps(check(wrong).answer))
    mixed["kwargs"]["evaluations"] = right_ev[:1] + mixed["kwargs"]["evaluations"][1:]
    assert _grader_verdict(check, mixed)[0] == NOT_YET
    verdict, msg = _grader_verdict(check, dict(mixed, kwargs={"evaluations": right_ev[:2]}))
    assert verdict == NOT_YET and "results of your function" in msg


# --- hidden inputs: the grader's seed ---------------------------------------------------------

def _graded(check, fn, monkeypatch, seed):
    """``check(fn)`` in a grading kernel whose grader chose ``seed``, through JSON."""
    monkeypatch.setenv(GRADING_ENV, "1")
    monkeypatch.setenv(GRADER_SEED_ENV, str(seed))
    fb = check(fn)
    monkeypatch.delenv(GRADER_SEED_ENV)
    return fb, json.loads(json.dumps(fb.answer, allow_nan=False))


def _table(fn, inputs):
    """A function that hard-codes ``fn``'s outputs at ``inputs`` (the check's fixed ones, read
    from the library) and returns zeros anywhere else."""
    known = {np.asarray(x).tobytes(): fn(*x) for x in inputs}

    def lookup(*x):
        return known.get(np.concatenate([np.ravel(v) for v in x]).tobytes(),
                         np.zeros_like(fn(*x)))
    return lookup


@pytest.mark.parametrize(("check", "right", "fixed"), [
    (check_dropped_curvature, _right, [(q,) for q in CHECK_CONFIGURATIONS]),
    (check_second_order_distance, _taylor, [(qb, q) for qb, q in CHECK_PAIRS])])
def test_outputs_written_down_for_the_fixed_inputs_fail_at_the_grader_s(check, right, fixed,
                                                                       monkeypatch):
    table = _table(right, fixed)
    assert check(table).solved and check(right).solved    # the student's feedback: fixed inputs
    seed = 20261220
    for fn, verdict in ((right, SOLVED), (table, NOT_YET)):
        fb, answer = _graded(check, fn, monkeypatch, seed)
        assert answer["kwargs"]["seed"] == seed
        assert fb.solved is (verdict == SOLVED)
        assert _grader_verdict(check, answer, seed) == (verdict, fb.message)
    # computed for another seed, or outside grading (fixed inputs only): not the grader's inputs
    _, other = _graded(check, right, monkeypatch, seed + 1)
    verdict, msg = _grader_verdict(check, other, seed)
    assert verdict == NOT_YET and "other inputs than the grader chose" in msg
    outside = json.loads(json.dumps(check(right).answer))
    assert _grader_verdict(check, outside, seed)[0] == NOT_YET
    # the judge draws the inputs from the grader's seed, not from the payload's claim
    other["kwargs"]["seed"] = seed
    assert _grader_verdict(check, other, seed)[0] == NOT_YET


def test_the_draws_are_deterministic_in_the_seed_and_cover_their_ranges():
    confs = np.array([draw_configurations(s) for s in range(40)])        # (40, 5, 2)
    pairs = np.array([draw_pairs(s) for s in range(40)])                 # (40, 5, 2, 2)
    assert np.array_equal(confs[7], draw_configurations(7))
    assert np.array_equal(pairs[7], draw_pairs(7))
    assert len({c.tobytes() for c in confs}) == 40 and len({p.tobytes() for p in pairs}) == 40
    low, high = DRAW_BOX[:, 0], DRAW_BOX[:, 1]
    for points in (confs.reshape(-1, 2), pairs[:, :, 0].reshape(-1, 2)):
        assert np.all(points >= low) and np.all(points <= high)
        # spread over the box, not bunched in a corner of it
        assert np.all(points.min(axis=0) < low + 0.2 * (high - low))
        assert np.all(points.max(axis=0) > high - 0.2 * (high - low))
    d = ARM.table_distance(confs, Y0)                                     # (40, 5)
    on_low, on_high = DRAW_ON_TABLE
    assert np.all(d[:, :2] > on_high) and np.all(d[:, 3:] < -on_high)
    assert np.all((np.abs(d[:, 2]) >= on_low) & (np.abs(d[:, 2]) <= on_high))
    r = np.linalg.norm(pairs[:, :, 1] - pairs[:, :, 0], axis=-1)         # (40, 5)
    slack = 2e-3                                                          # rounding to 1 mrad
    assert np.all((r[:, :4] > DRAW_NEAR[0] - slack) & (r[:, :4] < DRAW_NEAR[1] + slack))
    assert np.all((r[:, 4] > DRAW_FAR[0] - slack) & (r[:, 4] < DRAW_FAR[1] + slack))
    for qb, q in pairs.reshape(-1, 2, 2):
        quad = abs(_taylor(qb, q) - _taylor(qb, q, 0.0))
        assert quad >= DRAW_MIN_QUAD
