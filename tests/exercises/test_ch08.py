"""Exercise checks of chapter 8 get a right and a typical wrong answer."""

import numpy as np

from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.exercises.ch08 import check_cartesian_stiffness, check_soft_start
from acmpc_lib.studies.stiffness import JointImpedance, StiffnessPoint, stiffness_ellipse


def test_cartesian_stiffness_right_and_wrong():
    J = TwoLinkArm().jacobian(np.array([0.4, 0.9]))
    K_q = np.array([[3000.0, 200.0], [150.0, 900.0]])
    Jinv = np.linalg.inv(J)
    assert check_cartesian_stiffness(Jinv.T @ K_q @ Jinv, K_q, J).solved
    wrong = check_cartesian_stiffness(J.T @ K_q @ J, K_q, J)
    assert not wrong.solved and "other way" in wrong.message
    assert not check_cartesian_stiffness(K_q, K_q, J).solved  # the notebook's default


def _point(t, K_x):
    imp = JointImpedance(np.eye(2), np.eye(2), np.zeros(2), np.zeros(2), np.zeros(2))
    return StiffnessPoint(t, None, imp, stiffness_ellipse(K_x, np.zeros(2)))


def test_soft_start_right_and_wrong():
    assert check_soft_start([_point(5, np.diag([-5e4, 6e4]))]).solved
    assert not check_soft_start([_point(5, np.diag([3.5e4, 4e6]))]).solved  # ACLQR-like
    assert not check_soft_start([_point(6, np.diag([-5e4, 6e4]))]).solved  # wrong step
