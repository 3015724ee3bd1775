"""Exercise checks of chapter 8 get a right and a typical wrong answer."""

import numpy as np

from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.exercises.ch08 import check_cartesian_stiffness, check_soft_start
from acmpc_lib.studies.stiffness import JointImpedance, StiffnessPoint, stiffness_ellipse


def test_cartesian_stiffness_right_and_wrong():
    J = TwoLinkArm().jacobian(np.array([0.4, 0.9]))
    K_q = np.array([[3000.0, 200.0], [150.0, 900.0]])
    Jinv = np.linalg.inv(J)
    fb = check_cartesian_stiffness(Jinv.T @ K_q @ Jinv, K_q, J)
    assert fb.solved and "eigenvalues" in fb.message
    wrong = check_cartesian_stiffness(J.T @ K_q @ J, K_q, J)
    assert not wrong.solved and "other way" in wrong.message
    fb = check_cartesian_stiffness(K_q, K_q, J)  # the notebook's default
    assert not fb.solved and "still the joint stiffness" in fb.message


def _point(t, K_x):
    imp = JointImpedance(np.eye(2), np.eye(2), np.zeros(2), np.zeros(2), np.zeros(2))
    return StiffnessPoint(t, None, imp, stiffness_ellipse(K_x, np.zeros(2)))


def test_soft_start_right_and_wrong():
    fb = check_soft_start([_point(5, np.diag([-5e4, 6e4]))])
    assert fb.solved and "-50000 N/m" in fb.message
    fb = check_soft_start([_point(5, np.diag([3.5e4, 4e6]))])  # ACLQR-like
    assert not fb.solved and "pulls back in every direction" in fb.message
    fb = check_soft_start([_point(6, np.diag([-5e4, 6e4]))])  # wrong step
    assert not fb.solved and "no end-effector stiffness at t = 5" in fb.message


def test_cartesian_stiffness_absurd_and_malformed():
    J = TwoLinkArm().jacobian(np.array([0.4, 0.9]))
    K_q = np.array([[3000.0, 200.0], [150.0, 900.0]])
    Jinv = np.linalg.inv(J)
    fb = check_cartesian_stiffness(K_q, K_q, J)
    assert not fb.solved and "still the joint stiffness" in fb.message
    fb = check_cartesian_stiffness(Jinv @ K_q @ Jinv.T, K_q, J)
    assert not fb.solved and "wrong sides" in fb.message
    fb = check_cartesian_stiffness(np.zeros((2, 2)), K_q, J)
    assert not fb.solved and "does not reproduce" in fb.message
    fb = check_cartesian_stiffness(np.full((2, 2), np.nan), K_q, J)
    assert not fb.solved and "non-finite entry" in fb.message and "shape" not in fb.message
    fb = check_cartesian_stiffness("K", K_q, J)
    assert not fb.solved and "string" in fb.message
    fb = check_cartesian_stiffness(np.eye(3), K_q, J)
    assert not fb.solved and "shape 3x3" in fb.message
    fb = check_cartesian_stiffness(K_q, K_q, np.zeros((2, 2)))
    assert not fb.solved and "singular" in fb.message


def test_soft_start_malformed():
    fb = check_soft_start("points")
    assert not fb.solved and "string" in fb.message
    fb = check_soft_start([_point(5, np.diag([np.nan, 6e4]))])
    assert not fb.solved and "not finite" in fb.message
    fb = check_soft_start([])
    assert not fb.solved and "no end-effector stiffness" in fb.message
