"""Tests of the sliding extension (thesis 6.2): measurement reconciliation and force law."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.controllers.base import StepStats
from acmpc_lib.controllers.sliding_extension import (
    SlidingExtension,
    SlidingExtensionConfig,
    shift_height,
    sliding_window,
)
from acmpc_lib.errors import ProblemDefinitionError

TAU = 0.01
Y_TABLE = -0.65


class RecordingController:
    """A stand-in inner controller: zero torque, remembers what it was shown."""

    name = "recorder"

    def __init__(self) -> None:
        self.seen: list[tuple[int, np.ndarray, np.ndarray]] = []
        self._stats = StepStats()

    @property
    def stats(self) -> StepStats:
        return self._stats

    def setup(self) -> None:
        pass

    def reset(self) -> None:
        self.seen = []

    def make_step(self, t, q, dq):
        self.seen.append((t, np.array(q), np.array(dq)))
        return np.zeros(2)


@pytest.fixture(scope="module")
def synthetic_plan():
    """12 steps: 3 above the table, 6 sliding on it (EE x from 0.2 to -0.2), 3 above."""
    arm = TwoLinkArm()
    base = np.linspace([0.6, 0.3], [-0.6, 0.9], 12)
    heights = np.array([0.08, 0.04, 0.01, 0, 0, 0, 0, 0, 0, 0.01, 0.04, 0.08]) + Y_TABLE
    plan = np.array([shift_height(arm, q, h - arm.forward_kinematics(q)[1])
                     for q, h in zip(base, heights, strict=True)])
    prefix = np.array([plan[0], plan[0]])
    return arm, plan, prefix


def test_shift_height_is_the_projection_onto_the_height_level_set():
    arm = TwoLinkArm()
    for q in ([0.3, 0.8], [1.2, -0.05], [-0.9, 1.6]):  # the second is nearly stretched
        q = np.array(q)
        qs = shift_height(arm, q, -0.04)
        assert arm.forward_kinematics(qs)[1] - arm.forward_kinematics(q)[1] == pytest.approx(
            -0.04, abs=1e-10)
        # to first order the step is the minimal joint change, along grad p_y
        grad = arm.jacobian(q)[1]
        small = shift_height(arm, q, 1e-4) - q
        np.testing.assert_allclose(small, grad * 1e-4 / (grad @ grad), atol=1e-7)


def test_sliding_window_and_errors(synthetic_plan):
    arm, plan, _ = synthetic_plan
    gap = arm.forward_kinematics(plan)[:, 1] - Y_TABLE
    assert sliding_window(gap) == (3, 8)
    with pytest.raises(ProblemDefinitionError, match="never touches"):
        sliding_window(gap + 0.1)
    with pytest.raises(ProblemDefinitionError, match="mode"):
        SlidingExtensionConfig(mode="magic")
    with pytest.raises(ProblemDefinitionError, match="contact_sensor"):
        SlidingExtension(RecordingController(), arm, plan, synthetic_plan[2], Y_TABLE, TAU,
                         SlidingExtensionConfig(mode="adapt"))


def test_projection_shows_the_plan_height(synthetic_plan):
    arm, plan, prefix = synthetic_plan
    inner = RecordingController()
    ext = SlidingExtension(inner, arm, plan, prefix, Y_TABLE, TAU,
                           SlidingExtensionConfig(mode="project", lead_steps=0,
                                                  fade_steps=2))
    ext.reset()
    d = -0.03  # the real arm slides 3 cm below the plan (a lower table)
    for t in range(len(plan)):
        x_prev = plan[t - 1] if t >= 1 else prefix[-1]
        x_prev2 = plan[t - 2] if t >= 2 else prefix[0]
        q = shift_height(arm, x_prev, d)
        dq = (q - shift_height(arm, x_prev2, d)) / TAU
        ext.make_step(t, q, dq)
        _, q_seen, dq_seen = inner.seen[-1]
        if ext.in_window(t):
            # the MPC sees the plan's height and the plan's normal velocity
            assert arm.forward_kinematics(q_seen)[1] == pytest.approx(
                arm.forward_kinematics(x_prev)[1], abs=1e-7)
            v_seen = (arm.forward_kinematics(q_seen)[1]
                      - arm.forward_kinematics(q_seen - TAU * dq_seen)[1]) / TAU
            v_plan = (arm.forward_kinematics(x_prev)[1] - arm.forward_kinematics(x_prev2)[1]) / TAU
            assert v_seen == pytest.approx(v_plan, abs=1e-7)
        elif t < ext.first_step:
            np.testing.assert_allclose(q_seen, q)
    # after the window the shift fades out linearly (2/3, 1/3, 0 of the last one)
    shifts = [entry["shift"] for entry in ext.log]
    last = ext.last_step
    np.testing.assert_allclose(shifts[last + 1:], [2 / 3 * shifts[last], 1 / 3 * shifts[last], 0],
                               atol=1e-12)
    np.testing.assert_allclose(inner.seen[-1][1], q)


class SeamRecordingController(RecordingController):
    """A stand-in with a seam, like ACMPCController: records the prefix its seam builds."""

    def __init__(self, arm) -> None:
        from acmpc_lib.arm.seam import ZeroOrderHoldSeam

        super().__init__()
        self.seam = ZeroOrderHoldSeam(arm, None, tau=TAU, mode="exact")
        self.prefixes: list[np.ndarray] = []

    def reset(self) -> None:
        super().reset()
        self.seam.reset()
        self.prefixes = []

    def make_step(self, t, q, dq):
        self.prefixes.append(self.seam.prefix(t, q, dq))
        return super().make_step(t, q, dq)


def test_the_inner_seam_sees_the_shifted_measured_previous_position(synthetic_plan):
    """The seam's prefix rule: x_{t-2} is the position measured at step t-1 (not q - tau dq),
    shifted like the extension shifts it, also where the shift changes (window entry)."""
    arm, plan, prefix = synthetic_plan
    inner = SeamRecordingController(arm)
    ext = SlidingExtension(inner, arm, plan, prefix, Y_TABLE, TAU,
                           SlidingExtensionConfig(mode="project", lead_steps=0, fade_steps=2))
    ext.reset()
    d = -0.03
    measured = []
    for t in range(len(plan)):
        q = shift_height(arm, plan[t - 1] if t >= 1 else prefix[-1], d)
        dq = np.array([0.3, -0.2])  # inconsistent with the positions on purpose
        measured.append(q)
        ext.make_step(t, q, dq)
        z = inner.prefixes[-1]
        np.testing.assert_allclose(z[1], inner.seen[-1][1])  # x_{t-1} is the shown q
        if t == 0:
            np.testing.assert_allclose(z[0], inner.seen[-1][1] - TAU * inner.seen[-1][2])
        elif ext.in_window(t):
            # the measured previous position, moved onto the plan's height at t - 2
            assert arm.forward_kinematics(z[0])[1] == pytest.approx(
                ext._plan_height(t - 2), abs=1e-9)
            np.testing.assert_allclose(z[0], shift_height(
                arm, measured[t - 1], ext._plan_height(t - 2)
                - arm.forward_kinematics(measured[t - 1])[1]), atol=1e-12)
        elif t < ext.first_step:
            np.testing.assert_allclose(z[0], measured[t - 1])
    # reset forgets the previous measurement: the first step falls back to q - tau dq
    ext.reset()
    q, dq = measured[4], np.array([0.3, -0.2])
    ext.make_step(4, q, dq)
    z = inner.prefixes[-1]
    assert arm.forward_kinematics(z[0])[1] == pytest.approx(ext._plan_height(2), abs=1e-9)
    np.testing.assert_allclose(z[0], shift_height(
        arm, q - TAU * dq, ext._plan_height(2) - arm.forward_kinematics(q - TAU * dq)[1]),
        atol=1e-12)


def test_adaptation_freezes_the_first_contact_height(synthetic_plan):
    arm, plan, prefix = synthetic_plan
    inner = RecordingController()
    readings = [0, 0, 0, 0, 0, 250.0, 300.0, 280.0, 310, 0, 0, 0]  # contact from t = 5
    now = [0]
    ext = SlidingExtension(inner, arm, plan, prefix, Y_TABLE, TAU,
                           SlidingExtensionConfig(mode="adapt", lead_steps=0, fade_steps=0),
                           contact_sensor=lambda: readings[now[0]])
    ext.reset()
    d = 0.02  # the real table (and the arm on it) 2 cm higher
    heights = []
    for t in range(len(plan)):
        q = shift_height(arm, plan[t - 1] if t >= 1 else prefix[-1], d)
        heights.append(arm.forward_kinematics(q)[1])
        now[0] = t
        ext.make_step(t, q, np.zeros(2))
    assert ext.offset_estimate == pytest.approx(heights[5] - Y_TABLE)
    for t, q_seen, _ in inner.seen:
        shift = arm.forward_kinematics(q_seen)[1] - heights[t]
        expected = -ext.offset_estimate if 5 <= t <= ext.last_step else 0.0
        assert shift == pytest.approx(expected, abs=1e-7)


def test_force_law_pushes_into_the_table(synthetic_plan):
    arm, plan, prefix = synthetic_plan
    cfg = SlidingExtensionConfig(target_force=400.0, normal_damping=800.0, lead_steps=0)
    ext = SlidingExtension(RecordingController(), arm, plan, prefix, Y_TABLE, TAU, cfg)
    ext.reset()
    t = 5  # inside the window, at rest relative to the (sliding, horizontal) plan
    q = plan[t - 1]
    dq = (plan[t - 1] - plan[t - 2]) / TAU
    u = ext.make_step(t, q, dq)
    f = np.linalg.solve(arm.jacobian(q).T, u)  # the Cartesian force these torques exert
    assert f[1] == pytest.approx(-400.0, rel=1e-6)  # on the plan: v_rel = 0
    assert f[0] == pytest.approx(0.0, abs=1e-6)
    # moving down 1 m/s faster than the plan (> F/D_n) brakes: the law then pulls up
    q_prev = shift_height(arm, q - TAU * dq, 0.01)
    dq_fast = (q - q_prev) / TAU
    u_fast = ext.make_step(t, q, dq_fast)
    _, q_seen, dq_seen = ext.inner.seen[-1]
    u_law = u_fast - (arm.bias(q, dq_fast) - arm.bias(q_seen, dq_seen))  # minus the model fix
    assert np.linalg.solve(arm.jacobian(q).T, u_law)[1] == pytest.approx(-400.0 + 800.0,
                                                                        rel=1e-6)
    # outside the window nothing is added
    assert np.allclose(ext.make_step(0, prefix[-1], np.zeros(2)), 0.0)


def test_closed_loop_on_a_lower_table_slides_where_plain_acmpc_does_not():
    """Scenario 4 with the table 2 cm lower than planned, one noise seed (measured first,
    smooth seam: plain ACMPC never reaches it, its seam's free-motion map does not brake on
    the missing table and the MPC keeps the arm on its plan; the extension is in contact at
    0.96)."""
    from acmpc_lib.studies.sliding import run_offset_study, study_table

    rows = {(r["controller"], r["offset"]): r
            for r in study_table(run_offset_study([-0.02], seeds=(0,)))}
    plain, ext = rows[("acmpc", -0.02)], rows[("acmpc_extended", -0.02)]
    assert plain["sliding_fraction_min"] < 0.5
    assert ext["sliding_fraction_min"] >= 0.8
    # the force regulator's mean is its target F (1500 N) within 20 %, the peak that of the
    # drift bringing the arm down onto the lower table: a few times F, far from the 200 kN
    # the simulator allows (PENETRATION_MAX)
    target = ext_config_target()
    assert abs(ext["force_mean"] / target - 1) < 0.2
    assert target < ext["force_max"] < 10 * target


def ext_config_target() -> float:
    from acmpc_lib.controllers.sliding_extension import SlidingExtensionConfig

    return float(SlidingExtensionConfig().target_force)


def test_cli_scenario_4_extension(capsys):
    import json

    from acmpc_lib.cli import main

    assert main(["scenario", "4", "--extension", "--table-offset", "-0.03", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    ctrls = out["controllers"]
    assert set(ctrls) == {"acmpc", "acmpc_extended"}
    assert set(ctrls["acmpc"]) == set(ctrls["acmpc_extended"])
    assert ctrls["acmpc_extended"]["sliding_fraction"] > ctrls["acmpc"]["sliding_fraction"]
    assert out["params"]["table_offset"] == -0.03
    # the extension belongs to scenario 4
    assert main(["scenario", "1", "--extension", "--json"]) == 2


def test_on_an_arm_with_a_3d_contact_point_the_height_is_the_last_coordinate():
    """The UR5 (x, y, z): shift_height moves the tool's z by dy, and in the closed loop the
    extension presses along +z (scenario 4, noise-free: it slides through the planned phase,
    pressing harder than plain ACMPC)."""
    pytest.importorskip("pinocchio", reason="pin is pinned in environment.txt")
    from acmpc_lib.studies.scenarios import plan_task, run_scenario, scenario_config
    from acmpc_lib.tasks.sliding import initial_guesses
    from acmpc_lib.tasks.ur5 import START, ur5_wipe_task

    config = ur5_wipe_task()
    arm = config.arm
    q = np.asarray(START)
    moved = arm.forward_kinematics(shift_height(arm, q, 0.02)) - arm.forward_kinematics(q)
    assert moved[-1] == pytest.approx(0.02, abs=1e-10)
    planned = plan_task(config, {"straight_line": initial_guesses(config)["straight_line"]})
    run = run_scenario(4, {"acmpc": 10, "acmpc_extended": None},
                       scenario_config(4, noise_sigma=0.0), seed=0, n_jobs=1, planned=planned)
    (plain,), (ext,) = run.metrics["acmpc"], run.metrics["acmpc_extended"]
    assert ext.sliding_fraction >= 0.9
    assert ext.contact_force_mean > plain.contact_force_mean
