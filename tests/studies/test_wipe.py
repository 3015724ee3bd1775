"""The UR5's wipe in the closed loop (chapter 12, issue 27.3): the torque budget, the
tool's tilt against the UR5's kinematics, and the push on the tool."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio", reason="pin is pinned in environment.txt")

from acmpc_lib.arm.pinocchio_arm import course_robot  # noqa: E402
from acmpc_lib.errors import ProblemDefinitionError  # noqa: E402
from acmpc_lib.studies import wipe  # noqa: E402
from acmpc_lib.tasks.ur5 import START, TARGET, tool_tilt  # noqa: E402


@pytest.fixture(scope="module")
def planned():
    return wipe.plan_wipe()


def test_the_plan_does_not_depend_on_the_period_so_one_plan_budgets_every_period(planned):
    """The positions planned at 0.01 s and at the wipe's period agree to the solver's
    precision (the cost has no tau); the torque budget of the period is within every rating
    and the thesis's 0.01 s is beyond the shoulder's; torques grow as the period shrinks."""
    fast = wipe.plan_wipe(tau=0.01)
    assert np.max(np.abs(fast.plan.x - planned.plan.x)) < 1e-7
    use = wipe.torque_use(planned)
    assert use.shape == (6,) and np.all(use <= 1.0)
    assert wipe.torque_use(planned, 0.01)[1] > 1.0
    np.testing.assert_allclose(wipe.torque_use(fast), wipe.torque_use(planned, 0.01),
                               rtol=1e-6)
    periods = [0.01, 0.015, 0.02, 0.025]
    peaks = [wipe.torque_use(planned, t).max() for t in periods]
    assert all(a > b for a, b in zip(peaks, peaks[1:], strict=False))


def test_tool_tilt_is_the_sum_of_the_three_parallel_joints():
    """With the wrist's second joint at -pi/2 the UR5's tool axis stays in the vertical
    plane of joints 2-4, whose axes are parallel: its tilt is |q2 + q3 + q4 + pi/2|
    (wrapped), at any pan and any last-joint angle; the wipe's start and target are level."""
    arm = course_robot("ur5")
    rng = np.random.default_rng(4)
    q = rng.uniform(-np.pi, np.pi, (40, 6))
    q[:, 4] = -np.pi / 2
    pitch = np.angle(np.exp(1j * (q[:, 1] + q[:, 2] + q[:, 3] + np.pi / 2)))
    # 1e-10: the URDF writes pi/2 as 1.57079632679 (5e-12 short), as its source does
    np.testing.assert_allclose(tool_tilt(arm, q), np.abs(pitch), rtol=0, atol=1e-10)
    assert tool_tilt(arm, np.array(START)) < 1e-10 and tool_tilt(arm, np.array(TARGET)) < 1e-10


def test_the_push_on_the_tool_plays_out_longest_under_replanning(planned):
    """Noise-free, the push alone: every controller leaves the band and comes back (finite
    t_b, the arm is not lost), full replanning yields the longest and ACLQR the shortest,
    ACMPC H = 10 in between, as in the thesis's Table 5.1; ACMPC keeps the tool within a
    millimetre of the table through the sliding phase."""
    names = {"replanning": 50, "acmpc_h10": 10, "aclqr": 1}
    run = wipe.wipe_scenario(planned, controllers=names, noise_sigma=0.0)
    m = {n: run.metrics[n][0] for n in names}
    assert all(0 < v.t_b < np.inf for v in m.values())
    assert m["replanning"].t_b > m["acmpc_h10"].t_b > m["aclqr"].t_b
    assert m["acmpc_h10"].intersample_gap_max_mm < 1.0
    assert all(v.fallbacks == 0 for v in m.values())


def test_the_wipe_config_follows_the_plan_and_names_an_arm_without_ratings(planned):
    c = wipe.wipe_config(planned)
    ratings = planned.task.config.arm.joint_limits.torque
    np.testing.assert_allclose(c.noise_sigma, wipe.NOISE_FRACTION * ratings, rtol=1e-15)
    assert abs(c.pid_omega * planned.task.config.tau - wipe.PID_OMEGA_TAU) < 1e-15
    assert len(c.disturbance_force) == 3 and c.tolerance == wipe.WIPE_TOLERANCE
    assert wipe.wipe_config(planned, noise_sigma=0.0).noise_sigma == 0.0
    from acmpc_lib.studies.scenarios import PlannedTask

    two = course_robot("two-link")
    two.model.effortLimit[:] = 0.0  # URDF effort="0": no rating stated
    unrated = PlannedTask(type("T", (), {"config": type("C", (), {
        "arm": two, "xi": 0.025, "tau": 0.01})()})(), None, np.zeros(0, int))
    with pytest.raises(ProblemDefinitionError, match="no torque ratings"):
        wipe.wipe_config(unrated)


def test_torque_times_tau_squared_is_affine_in_tau_squared(planned):
    """The plan's torques at period tau are ``K / tau^2 + G``: the accelerations and the
    velocity products scale as 1/tau^2 and gravity does not. So ``u tau^2`` is affine in
    ``tau^2``, entry by entry, exactly (to round-off) over three periods."""
    from acmpc_lib.arm.transcription import trajectory_torques

    c = planned.task.config
    taus = np.array([0.01, 0.02, 0.04])
    scaled = [trajectory_torques(c.arm, planned.problem.prefix, planned.plan.x, t) * t**2
              for t in taus]
    slope = (scaled[1] - scaled[0]) / (taus[1] ** 2 - taus[0] ** 2)
    predicted = scaled[0] + slope * (taus[2] ** 2 - taus[0] ** 2)
    assert np.max(np.abs(predicted - scaled[2])) <= 1e-12 * np.max(np.abs(scaled[2])) + 1e-15
