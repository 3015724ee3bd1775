"""Chapter 11 exercise checks: the correct answer and typical wrong ones for each."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.exercises.ch11 import check_dropped_curvature, check_second_order_distance

ARM = TwoLinkArm()
Y0, XI = -0.65, 0.025


def _right(q):
    return 2 * XI * ARM.table_distance(q, Y0) * ARM.table_distance_hessian(q)


@pytest.mark.parametrize(("answer", "solved", "words"), [
    (_right, True, "Correct"),
    (lambda q: None, False, "None"),
    (lambda q: 0.5 * _right(q), False, "half"),
    (lambda q: -_right(q), False, "sign"),
    (lambda q: 2 * XI * np.outer(ARM.table_distance_jacobian(q),
                                 ARM.table_distance_jacobian(q)), False, "Gauss-Newton part"),
    (lambda q: np.zeros(3), False, "shape"),
    (lambda q: 1 / 0, False, "ZeroDivisionError"),
])
def test_11_1(answer, solved, words):
    fb = check_dropped_curvature(answer, ARM, Y0, XI)
    assert fb.solved is solved and words in fb.message


def _pairs():
    rng = np.random.default_rng(2)
    bars = np.array([[0.78, 0.2], [0.3, 0.9], [1.2, -0.1]])
    return [(b, b + 0.05 * rng.standard_normal(2)) for b in bars]


def _taylor(q_bar, q, half=0.5):
    d = q - q_bar
    return float(ARM.table_distance(q_bar, Y0) + ARM.table_distance_jacobian(q_bar) @ d
                 + half * d @ ARM.table_distance_hessian(q_bar) @ d)


@pytest.mark.parametrize(("answer", "solved", "words"), [
    (_taylor, True, "Correct"),
    (lambda b, q: None, False, "None"),
    (lambda b, q: _taylor(b, q, half=1.0), False, "1/2"),
    (lambda b, q: _taylor(b, q, half=0.0), False, "off by"),
])
def test_11_2(answer, solved, words):
    fb = check_second_order_distance(answer, ARM, Y0, _pairs())
    assert fb.solved is solved and words in fb.message


def test_11_2_needs_informative_pairs():
    q = np.array([0.5, 0.5])
    assert not check_second_order_distance(_taylor, ARM, Y0, [(q, q)]).solved
    assert not check_second_order_distance(_taylor, ARM, Y0, []).solved
