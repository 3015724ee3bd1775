"""Chapter 10 exercise checks: a correct and a typical wrong answer for each."""

from __future__ import annotations

import json

import numpy as np
import pytest
import qpsolvers
import scipy.sparse as sp

from acmpc_lib.course.grade import NOT_YET, SOLVED, _grader_verdict
from acmpc_lib.exercises import GRADER_SEED_ENV, GRADING_ENV
from acmpc_lib.exercises.ch10 import (
    HIDDEN_HORIZONS,
    check_osqp_accuracy,
    check_qp_size,
    draw_horizons,
)


def _step_like_qp(H: int, seed: int = 0) -> qpsolvers.Problem:
    """A QP shaped like an ACMPC step: 2H angles + H slacks, G = [table rows; -s <= 0]."""
    rng = np.random.default_rng(seed + H)
    nx, ns = 2 * H, H
    D = sp.csr_matrix(np.eye(nx) - 2 * np.eye(nx, k=-2) + np.eye(nx, k=-4))
    P = sp.block_diag([2 * (D.T @ D) + 0.1 * sp.eye(nx), 2e-6 * sp.eye(ns)]).tocsc()
    q = np.concatenate([rng.standard_normal(nx), 1e3 * np.ones(ns)])
    J = sp.lil_matrix((H, nx))
    for s in range(H):
        J[s, 2 * s:2 * s + 2] = rng.standard_normal(2)
    G = sp.vstack([sp.hstack([J, -sp.eye(H)]), sp.hstack([sp.csr_matrix((H, nx)),
                                                          -sp.eye(H)])]).tocsc()
    return qpsolvers.Problem(P, q, G, np.concatenate([0.1 * np.ones(H), np.zeros(H)]))


@pytest.fixture(scope="module")
def qps():
    return {H: _step_like_qp(H) for H in (1, 2, 5)}


def test_qp_size_correct_and_wrong(qps):
    right = check_qp_size(lambda H: {"variables": 3 * H, "inequalities": 2 * H,
                                     "equalities": 0}, qps)
    assert right.solved and "matches the QP" in right.message, right.message
    # typical mistake: forgetting the slacks
    wrong = check_qp_size(lambda H: {"variables": 2 * H, "inequalities": H,
                                     "equalities": 0}, qps)
    assert not wrong.solved and "slack" in wrong.message
    fb = check_qp_size(lambda H: None, qps)
    assert not fb.solved and "returns None" in fb.message
    fb = check_qp_size(lambda H: {"variables": 3 * H}, qps)
    assert not fb.solved and "has no entry" in fb.message
    fb = check_qp_size(lambda H: 1 / 0, qps)
    assert not fb.solved and "ZeroDivisionError" in fb.message


def test_osqp_accuracy_correct_and_wrong(qps):
    pb = _step_like_qp(10)
    default = check_osqp_accuracy(pb, {"eps_abs": 1e-3, "eps_rel": 1e-3})
    assert not default.solved and "Hint" in default.message
    tight = check_osqp_accuracy(pb, {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 200000})
    assert tight.solved and "agrees with Clarabel" in tight.message, tight.message
    bad = check_osqp_accuracy(pb, {"no_such_option": 1})
    assert not bad.solved and "not an OSQP setting" in bad.message


def test_qp_size_accepts_every_integer_form(qps):
    fb = check_qp_size(lambda H: {"variables": np.int64(3 * H), "inequalities": 2.0 * H,
                                  "equalities": np.float32(0)}, qps)
    assert fb.solved, fb.message


def test_qp_size_malformed(qps):
    for guess, words in [({"variables": "3H", "inequalities": 2, "equalities": 0}, "string"),
                         ({"variables": np.nan, "inequalities": 2, "equalities": 0},
                          "not a finite"),
                         ({"variables": 3.5, "inequalities": 2, "equalities": 0},
                          "whole number"),
                         ({"variables": -3, "inequalities": 2, "equalities": 0}, "out of range"),
                         ([3, 2, 0], "not a dict")]:
        fb = check_qp_size(lambda H, g=guess: g, qps)
        assert not fb.solved and words in fb.message, fb.message
    fb = check_qp_size("3H", qps)
    assert not fb.solved and "not a function" in fb.message


def test_osqp_polish_alone_is_not_accuracy():
    fb = check_osqp_accuracy(_step_like_qp(10), {"polish": True})
    assert not fb.solved and "polishing" in fb.message and "eps_abs" in fb.message


def test_osqp_settings_out_of_range_and_malformed():
    pb = _step_like_qp(5)
    for settings, words in [({"eps_abs": -1e-3}, "out of range"),
                            ({"eps_abs": "1e-9"}, "string"),
                            ({"eps_abs": np.nan}, "not a finite"),
                            ({"max_iter": 1e9}, "out of range"),
                            ({"max_iter": 10.5}, "whole number"),
                            ({"eps_abs": 0.0, "eps_rel": 0.0}, "never reaches"),
                            ({"no_such_option": 1}, "not an OSQP setting"),
                            ("eps_abs=1e-9", "not a dict")]:
        fb = check_osqp_accuracy(pb, settings)
        assert not fb.solved and words in fb.message and "OSQPException" not in fb.message
    fb = check_osqp_accuracy(pb, {"eps_abs": 1e-10, "eps_rel": 1e-10}, tol=1.0)
    assert not fb.solved and "agreement to 1e-06" in fb.message


def _graded(predict, qps, monkeypatch, seed):
    """``check_qp_size(predict, qps)`` in a grading kernel whose grader chose ``seed``, with
    its payload as it reaches the grader (through JSON)."""
    monkeypatch.setenv(GRADING_ENV, "1")
    monkeypatch.setenv(GRADER_SEED_ENV, str(seed))
    fb = check_qp_size(predict, qps)
    monkeypatch.delenv(GRADER_SEED_ENV)
    return fb, json.loads(json.dumps(fb.answer, allow_nan=False))


def test_sizes_written_down_for_the_chapter_s_horizons_fail_at_the_grader_s(monkeypatch):
    qps = {H: _step_like_qp(H) for H in (1, 2, 5, 10)}
    def right(H):
        return {"variables": 3 * H, "inequalities": 2 * H, "equalities": 0}
    table = {H: right(H) for H in qps}           # read off the chapter's table of sizes
    assert check_qp_size(table.__getitem__, qps).solved
    seed = 7
    hidden = draw_horizons(seed, list(qps))
    fb, answer = _graded(right, qps, monkeypatch, seed)
    assert fb.solved and f"H = {hidden}" in fb.message
    assert _grader_verdict(check_qp_size, answer, seed) == (SOLVED, fb.message)
    fb, answer = _graded(table.__getitem__, qps, monkeypatch, seed)
    assert not fb.solved and "KeyError" in fb.message and "the grader chose" in fb.message
    assert _grader_verdict(check_qp_size, answer, seed)[0] == NOT_YET
    # a formula right at the given horizons only (H in qps) is wrong at the hidden ones
    def patched(H):
        return right(H) if H in qps else right(H + 1)
    assert _grader_verdict(check_qp_size, _graded(patched, qps, monkeypatch, seed)[1],
                           seed)[0] == NOT_YET
    _, other = _graded(right, qps, monkeypatch, seed + 1)
    assert "other inputs" in _grader_verdict(check_qp_size, other, seed)[1]


def test_hidden_horizons_need_qps_with_gaps_whose_sizes_are_affine(monkeypatch):
    def right(H):
        return {"variables": 3 * H, "inequalities": 2 * H, "equalities": 0}
    seed = 11
    fb, answer = _graded(right, {H: _step_like_qp(H) for H in (1, 2, 3)}, monkeypatch, seed)
    assert not fb.solved and "leave none to choose" in fb.message
    # the QP handed in for H = 5 is one of another horizon: the sizes are not affine in H
    odd = {1: _step_like_qp(1), 2: _step_like_qp(2), 5: _step_like_qp(6)}
    fb, answer = _graded(lambda H: right(6 if H == 5 else H), odd, monkeypatch, seed)
    assert not fb.solved and "do not grow affinely" in fb.message
    assert _grader_verdict(check_qp_size, answer, seed)[0] == NOT_YET


def test_draw_horizons_is_deterministic_and_hides_only_unseen_horizons_in_range():
    given = [1, 2, 5, 10, 20]
    draws = [draw_horizons(s, given) for s in range(60)]
    assert draws[3] == draw_horizons(3, given)
    for d in draws:
        assert len(d) == HIDDEN_HORIZONS == len(set(d)) and d == sorted(d)
        assert all(1 <= h <= 20 and h not in given for h in d)
    assert {h for d in draws for h in d} == set(range(1, 21)) - set(given)
    assert draw_horizons(0, [1, 2, 3]) == [] and draw_horizons(0, [1, 3]) == [2]
