"""The UR5 (``data/robots/ur5.urdf``) and its wipe (issue 27.3): the robot description
against its source, the offline plan on six joints and a 3-D contact point, and a
noise-free closed loop that reproduces it.

The source check needs example-robot-data (``pip install -r benchmarks/requirements.txt``)
and is skipped without it, saying so.
"""

from __future__ import annotations

import sysconfig
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pinocchio", reason="pin is pinned in environment.txt")

from acmpc_lib.arm.pinocchio_arm import course_robot  # noqa: E402
from acmpc_lib.tasks.sliding import generate_trajectory, initial_guesses  # noqa: E402
from acmpc_lib.tasks.ur5 import TABLE_HEIGHT, ur5_wipe_task  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
ERD_UR5 = (Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share"
           / "example-robot-data" / "robots" / "ur_description" / "urdf" / "ur5_robot.urdf")


@pytest.mark.skipif(not ERD_UR5.is_file(), reason="example-robot-data is not installed "
                    "(pip install -r benchmarks/requirements.txt)")
def test_the_course_ur5_is_example_robot_datas():
    """M, the bias forces and the contact point (our "ee" = the source's "tool0") agree at
    100 random states: the description kept every number it needs."""
    import pinocchio as pin

    ours = pin.buildModelFromUrdf(str(ROOT / "data" / "robots" / "ur5.urdf"))
    theirs = pin.buildModelFromUrdf(str(ERD_UR5))
    assert ours.nq == theirs.nq == 6
    d1, d2 = ours.createData(), theirs.createData()
    f1, f2 = ours.getFrameId("ee"), theirs.getFrameId("tool0")
    rng = np.random.default_rng(0)
    for _ in range(100):
        q, v = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-3, 3, 6)
        np.testing.assert_allclose(pin.crba(ours, d1, q), pin.crba(theirs, d2, q),
                                   atol=1e-12, rtol=0)
        np.testing.assert_allclose(pin.nonLinearEffects(ours, d1, q, v),
                                   pin.nonLinearEffects(theirs, d2, q, v), atol=1e-10, rtol=0)
        pin.framesForwardKinematics(ours, d1, q)
        pin.framesForwardKinematics(theirs, d2, q)
        np.testing.assert_allclose(d1.oMf[f1].translation, d2.oMf[f2].translation, atol=1e-12)
    np.testing.assert_array_equal(ours.effortLimit, theirs.effortLimit)
    np.testing.assert_array_equal(ours.lowerPositionLimit, theirs.lowerPositionLimit)


@pytest.fixture(scope="module")
def wipe():
    config = ur5_wipe_task()
    return config, generate_trajectory(config)  # the default guesses (the straight line)


def test_a_3d_arm_starts_from_the_straight_line_only(wipe):
    """The multistart's via poses are planar (link 1 down through the table's plane): an
    arm with a 3-D contact point starts from the joint-space line start -> target alone."""
    config, result = wipe
    guesses = initial_guesses(config)
    assert list(guesses) == ["straight_line"] and len(result.candidates) == 1
    line = guesses["straight_line"]
    np.testing.assert_allclose(line[-1], config.target, rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.diff(line, 2, axis=0), 0.0, atol=1e-14)  # straight


def test_the_ur5_wipes_the_table(wipe):
    """The plan is a KKT point, inside the joint limits, and the tool crosses from one side
    to the other sliding on the table: on it (to the solver's precision) with a positive
    multiplier over a long phase, above it at the start and the end."""
    config, result = wipe
    arm, plan = config.arm, result.plan
    assert plan.x.shape == (50, 6) and arm.dim == 3
    assert plan.kkt.scaled_max <= 1e-8
    assert np.all(arm.joint_limits.violation(plan.x) <= 0)
    tool = np.array([arm.forward_kinematics(x) for x in plan.x])
    gap = tool[:, 2] - TABLE_HEIGHT
    assert gap.min() >= -1e-7                                     # never through the table
    on = np.nonzero(gap <= 1e-6)[0]
    lam = plan.multipliers("table")
    assert len(on) >= 15 and np.all(np.diff(on) == 1)             # one sliding phase
    assert np.all(lam[on[1:-1]] > 0)                              # pressed on, not touching
    assert gap[0] > 0.05 and gap[-1] > 0.05
    start, end = arm.forward_kinematics(np.asarray(config.start)), tool[-1]
    assert start[1] > 0.3 and end[1] < -0.3                       # across the table (y)
    assert np.linalg.norm(tool[on[-1], :2] - tool[on[0], :2]) > 0.3   # a wipe, not a touch


def test_the_noise_free_loop_reproduces_the_ur5_plan(wipe):
    """ACMPC (H = 10) on the pinocchio simulator of the same arm, noise-free: the closed loop
    follows the plan to a few mrad (the smooth seam's start-up lag) and its cost is the
    plan's within 5 %."""
    from acmpc_lib.studies.scenarios import plan_task, run_scenario, scenario_config

    config, _ = wipe
    planned = plan_task(config)
    run = run_scenario(1, {"acmpc_h10": 10}, scenario_config(1, noise_sigma=0.0), seed=0,
                       n_jobs=1, planned=planned)
    (m,), (r,) = run.metrics["acmpc_h10"], run.runs["acmpc_h10"]
    assert m.max_plan_error_rad < 5e-3, m.max_plan_error_rad
    assert abs(m.cost / planned.plan.cost - 1) < 0.05
    assert np.max(r.contact_force_fine) > 0                       # it slides in the loop too


def test_the_wipe_task_refuses_another_arm_and_a_table_above_the_tool():
    from acmpc_lib.errors import ProblemDefinitionError

    with pytest.raises(ProblemDefinitionError, match="six-joint"):
        ur5_wipe_task(course_robot("three-link-planar"))
    with pytest.raises(ProblemDefinitionError, match="below the table"):
        ur5_wipe_task(table_height=0.5)
