"""Issue 21: the default (smooth) seam judged between the samples, and on a moved table.

Each bound is relative to the plan's own numbers (its centred inverse-dynamics torques and its
cost), measured on the 1 ms substeps where the text says so.
"""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.arm.transcription import trajectory_torques
from acmpc_lib.studies.metrics import torque_stats
from acmpc_lib.studies.scenarios import planned_task, run_scenario, scenario_config

NOMINAL = ["aclqr", "acmpc_h2", "acmpc_h5", "acmpc_h10", "replanning", "pid", "pid_ct"]


@pytest.fixture(scope="module")
def planned():
    return planned_task(0.025)


@pytest.fixture(scope="module")
def plan_torque(planned):
    """``(largest |u|, increment RMS over t >= 2)`` of the plan's smooth torques [N m]."""
    c = planned.task.config
    return torque_stats(trajectory_torques(c.arm, planned.problem.prefix, planned.plan.x, c.tau))


@pytest.fixture(scope="module")
def nominal(planned):
    cfg = scenario_config(1, noise_sigma=0.0)
    return run_scenario(1, dict.fromkeys(NOMINAL), cfg, seed=0, n_jobs=1)


@pytest.mark.parametrize("name", NOMINAL)
def test_noise_free_loop_is_smooth_between_the_samples(nominal, planned, plan_torque, name):
    m, res = nominal.metrics[name][0], nominal.runs[name][0]
    u_max_plan, rms_plan = plan_torque
    assert m.max_plan_error_rad <= 0.02
    assert m.torque_max_nm <= 2.5 * u_max_plan  # bounds the kick that leaves rest
    assert m.torque_increment_rms_nm <= 3.0 * rms_plan
    assert m.intersample_gap_max_mm <= 2.0  # on the substeps of the planned sliding phase
    assert m.contact_force_peak_n <= 10e3  # whole run, substeps, first impact included
    assert m.fallbacks == 0
    # the metrics are what they say: recomputed from the run's own arrays
    inc = np.diff(res.u, axis=0)[1:]
    assert m.torque_increment_rms_nm == pytest.approx(np.sqrt(np.mean(inc**2)), rel=1e-12)
    assert m.contact_force_peak_n == pytest.approx(res.contact_force_fine.max(), rel=1e-12)
    # every controller pays at most 2 % of the plan's cost for it
    assert m.cost <= 1.02 * planned.plan.cost


@pytest.mark.parametrize("name", ["pid", "pid_ct"])
def test_pids_follow_their_executable_reference_exactly_without_noise(nominal, planned, name):
    """The PIDs' reference is a noise-free nominal run (the plan's LQR): the same
    simulator under the same torques, so the PID's error and feedback vanish."""
    from acmpc_lib.studies.scenarios import executable_reference

    ref = executable_reference(planned, scenario_config(1, noise_sigma=0.0))
    res = nominal.runs[name][0]
    np.testing.assert_allclose(res.q, ref.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.u, ref.u, rtol=0, atol=1e-6 * np.abs(ref.u).max())
    # ... and that reference is not the seam's open-loop copy of the plan, which lags
    from acmpc_lib.studies.metrics import closed_loop_cost
    from acmpc_lib.studies.scenarios import make_seam

    seam = make_seam(planned, scenario_config(1)).setup()
    _, q_open, _ = seam.trajectory(planned.problem.prefix[-1], np.zeros(2), planned.plan.x)
    open_cost = closed_loop_cost(planned.problem, q_open, np.zeros(2), planned.task.config.tau)
    assert nominal.metrics[name][0].cost < open_cost


def test_the_exact_seam_is_the_square_wave_the_smooth_one_removes(planned, nominal, plan_torque):
    exact = run_scenario(1, {"acmpc_h10": None}, scenario_config(1, noise_sigma=0.0,
                                                                  seam="exact"), n_jobs=1)
    m_exact = exact.metrics["acmpc_h10"][0]
    m_smooth = nominal.metrics["acmpc_h10"][0]
    assert m_exact.max_plan_error_rad < 1e-3 < m_smooth.max_plan_error_rad
    assert m_exact.torque_increment_rms_nm > 10 * plan_torque[1]
    assert m_smooth.torque_increment_rms_nm < m_exact.torque_increment_rms_nm / 5
    assert m_smooth.contact_force_peak_n < m_exact.contact_force_peak_n / 5


# bounds of issue 21.3 on the mean over 8 noisy seeds: table offset -> largest mean cost
TABLE_CASES = {-0.03: 0.04, 0.03: 0.05, 0.05: 0.055}


@pytest.mark.parametrize("offset", sorted(TABLE_CASES))
def test_robust_to_the_table_height(planned, offset):
    run = run_scenario(4, {"acmpc": None, "replanning": None},
                       scenario_config(4, table_offset=offset, H=10), seed=0, seeds=8,
                       n_jobs=1)
    for name in ("acmpc", "replanning"):
        ms = run.metrics[name]
        assert len(ms) == 8 and not run.failures
        assert np.mean([m.cost for m in ms]) <= TABLE_CASES[offset]
        assert max(m.contact_force_peak_n for m in ms) <= 20e3
        if offset < 0:  # no table to brake on: the arm stays near its plan
            dist = [np.max(np.linalg.norm(r.ee - r.plan_ee, axis=1)) for r in run.runs[name]]
            assert np.mean(dist) <= 0.05


@pytest.mark.parametrize("bad", [{"seam": "smoth"}, {"seam_weight": "0.8"},
                                 {"seam_weight": -1.0}, {"seam_weight": float("nan")},
                                 {"seam_weight": True}])
def test_scenario_config_names_a_bad_seam(bad):
    from acmpc_lib.errors import ProblemDefinitionError

    with pytest.raises(ProblemDefinitionError, match="seam"):
        scenario_config(1, **bad)


@pytest.mark.parametrize("bad", [(), (1.0, -1.0), (1.0, float("nan")), (True, 1.0), ("1", 1.0),
                                 -1.0, float("inf")])
def test_scenario_config_names_a_bad_noise(bad):
    from acmpc_lib.errors import ProblemDefinitionError

    with pytest.raises(ProblemDefinitionError, match="noise_sigma"):
        scenario_config(1, noise_sigma=bad)


def test_noise_per_joint_reaches_the_simulator_and_its_count_is_the_arms():
    """A per-joint ``noise_sigma`` (list or tuple) is kept as a tuple and drawn joint by
    joint; one entry per joint of the two-link arm or the simulator refuses it."""
    from acmpc_lib.errors import ProblemDefinitionError
    from acmpc_lib.studies.scenarios import make_simulator, planned_task

    config = scenario_config(1, noise_sigma=[3.0, 0.0])
    assert config.noise_sigma == (3.0, 0.0)
    planned = planned_task()
    sim = make_simulator(planned, config, seed=0)
    sim.reset(planned.problem.prefix[-1])
    sim.make_step(np.zeros(2))
    assert sim.log.noise[0, 1] == 0.0 and sim.log.noise[0, 0] != 0.0
    with pytest.raises(ProblemDefinitionError, match="3 entries"):
        make_simulator(planned, scenario_config(1, noise_sigma=(1.0, 1.0, 1.0)), seed=0)
