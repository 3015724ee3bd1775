"""Exercise checks of chapter 4 fed a correct and a typical wrong answer."""

from __future__ import annotations

import numpy as np

from acmpc_lib.arm.contact import TableContact, stable_step_size
from acmpc_lib.arm.robot import ArmParameters, TwoLinkArm
from acmpc_lib.exercises.ch04 import (
    PRESS_FORCE,
    TOOL_MASS,
    check_static_torque,
    check_stiffness_for_step,
    damping_ratio,
    exercise_41_pose,
    max_stable_stiffness,
    pose_on_table,
)


def test_41_static_torque():
    table = TableContact()
    default = TwoLinkArm()
    fb = check_static_torque(default, default.gravity(np.zeros(2)))
    assert not fb.solved and "end-effector mass is" in fb.message
    arm = TwoLinkArm(ArmParameters(m_ee=TOOL_MASS))
    q = exercise_41_pose(arm, table)
    # typical wrong answers: gravity alone (the table carries nothing), or J instead of J^T
    assert not check_static_torque(arm, arm.gravity(q)).solved
    wrong = arm.gravity(q) - arm.jacobian(q) @ np.array([0.0, PRESS_FORCE])
    fb = check_static_torque(arm, wrong)
    assert not fb.solved and "moves by" in fb.message
    right = arm.gravity(q) - arm.jacobian(q).T @ np.array([0.0, PRESS_FORCE])
    fb = check_static_torque(arm, right)
    assert fb.solved and "stays put" in fb.message, fb.message
    assert not check_static_torque(arm, np.array([np.nan, 0.0])).solved


def test_42_stiffness_for_step():
    arm = TwoLinkArm()
    fb = check_stiffness_for_step(arm, TableContact())  # default: too stiff
    assert not fb.solved and "stable only up to" in fb.message
    q = pose_on_table(arm, 0.3, -0.65)
    zeta = damping_ratio(arm, q, TableContact())
    k_max = max_stable_stiffness(arm, q, zeta, 0.01)
    # the bound is sharp: a bit above it the contact mode is unstable at 10 ms
    scaled = [TableContact(stiffness=f * k_max, damping=TableContact().damping * np.sqrt(
        f * k_max / TableContact().stiffness)) for f in (0.1, 0.8, 1.05)]
    assert stable_step_size(arm, q, scaled[1]) >= 0.01 > stable_step_size(arm, q, scaled[2])
    fb = check_stiffness_for_step(arm, scaled[0])  # too soft
    assert not fb.solved and "stable but soft" in fb.message
    fb = check_stiffness_for_step(arm, scaled[2])  # unstable
    assert not fb.solved and "stable only up to" in fb.message
    # typical wrong answer: lower k tenfold only; the damper is then overdamping (ratio > 1)
    fb = check_stiffness_for_step(arm, TableContact(stiffness=2e5))
    assert not fb.solved and "damping ratio" in fb.message
    fb = check_stiffness_for_step(arm, scaled[1])
    assert fb.solved and "runs with one 10 ms step" in fb.message, fb.message


def test_41_absurd_and_malformed():
    arm = TwoLinkArm(ArmParameters(m_ee=TOOL_MASS))
    q = exercise_41_pose(arm, TableContact())
    fb = check_static_torque(arm, arm.gravity(q))              # the table carries nothing
    assert not fb.solved and "free air" in fb.message
    fb = check_static_torque(arm, np.array([1e4, -1e4]))       # absurd torques
    assert not fb.solved and "moves by" in fb.message
    for bad, words in [("1, 2", "string"), (np.zeros(3), "must have 2 entries"),
                       (np.array([np.nan, 0.0]), "non-finite entry"), (None, "None")]:
        fb = check_static_torque(arm, bad)
        assert not fb.solved and words in fb.message, fb.message
    fb = check_static_torque("arm", np.zeros(2))
    assert not fb.solved and "TwoLinkArm" in fb.message


def test_42_absurd_and_malformed():
    arm = TwoLinkArm()
    fb = check_stiffness_for_step(arm, TableContact(), h=0.001)  # the question switched off
    assert not fb.solved and "control period" in fb.message
    fb = check_stiffness_for_step(arm, TableContact(stiffness=0.0))
    assert not fb.solved and "must be > 0" in fb.message
    fb = check_stiffness_for_step(arm, TableContact(height=-0.9))
    assert not fb.solved and "height" in fb.message
    fb = check_stiffness_for_step(arm, TableContact(damping=0.0))
    assert not fb.solved and "damping ratio is 0.00" in fb.message
    for bad, words in [("soft", "string"), (np.ones(2), "array"), (np.nan, "nan")]:
        fb = check_stiffness_for_step(arm, bad)
        assert not fb.solved and words in fb.message and "TableContact" in fb.message
    fb = check_stiffness_for_step(arm, TableContact(), h="10 ms")
    assert not fb.solved and "string" in fb.message
