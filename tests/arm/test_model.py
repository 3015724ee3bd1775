"""The arm protocol's small types: joint limits refuse bad data and measure violations."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.arm.model import ArmModel, JointLimits, check_vector
from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.errors import ProblemDefinitionError


def test_violation_is_the_distance_outside_the_box():
    lim = JointLimits(lower=[-1.0, -np.inf], upper=[1.0, 0.5], torque=[10.0, 5.0])
    q = np.array([[1.5, 0.0], [-1.25, 0.75], [0.0, -1e9]])
    assert np.array_equal(lim.violation(q), [[0.5, 0.0], [0.25, 0.25], [0.0, 0.0]])
    assert lim.n == 2 and lim.torque.dtype == float


@pytest.mark.parametrize("kw, match", [
    ({"lower": [0.0, 1.0], "upper": [1.0, 0.0]}, "lower <= upper"),
    ({"lower": [0.0, np.nan], "upper": [1.0, 1.0]}, "lower <= upper"),
    ({"lower": [0.0], "upper": [1.0, 1.0]}, "one length"),
    ({"lower": [0.0, 0.0], "upper": [1.0, 1.0], "torque": [1.0, 0.0]}, "positive"),
    ({"lower": [0.0, 0.0], "upper": [1.0, 1.0], "torque": [1.0]}, "positive"),
])
def test_bad_limits_are_definition_errors(kw, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        JointLimits(**kw)


def test_the_two_link_arm_is_an_arm_model_without_limits():
    arm = TwoLinkArm()
    assert isinstance(arm, ArmModel) and (arm.n, arm.dim) == (2, 2)
    assert arm.joint_limits.torque is None
    assert not np.any(arm.joint_limits.violation(np.array([1e6, -1e6])))
    with pytest.raises(ProblemDefinitionError, match="length 3"):
        check_vector("q", np.zeros((4, 2)), 3, model="a three-link arm")
