"""The closed-loop runner, the PID baseline, scenario seeding and the CLI's JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest

from acmpc_lib.arm.simulator import Simulator, simulate
from acmpc_lib.arm.transcription import trajectory_torques
from acmpc_lib.cli import main
from acmpc_lib.controllers import Controller, PIDController, PIDGains, StepStats
from acmpc_lib.studies.metrics import METRIC_NAMES, closed_loop_cost
from acmpc_lib.studies.scenarios import (
    error_to_plan,
    planned_task,
    psd_cost_to_go,
    run_closed_loop,
    run_scenario,
    scenario_config,
)


@pytest.fixture(scope="module")
def planned():
    return planned_task(0.025)


class Replay:
    """A trivial controller: plays a fixed torque sequence."""

    name = "replay"

    def __init__(self, torques: np.ndarray) -> None:
        self.torques = torques
        self.calls: list[int] = []

    @property
    def stats(self) -> StepStats:
        return StepStats(status="replay")

    def setup(self) -> None:
        pass

    def reset(self) -> None:
        self.calls = []

    def make_step(self, t: int, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        self.calls.append(t)
        return self.torques[t]


def _free_sim(planned, **kw) -> Simulator:
    return Simulator(planned.task.config.arm, None, tau=planned.task.config.tau,
                     record_substeps=True, **kw)


def test_runner_with_a_replay_controller_equals_the_open_loop_simulation(planned):
    plan, arm, tau = planned.plan, planned.task.config.arm, planned.task.config.tau
    u = trajectory_torques(arm, plan.problem.prefix, plan.x, tau)
    ctrl = Replay(u)
    assert isinstance(ctrl, Controller)
    res = run_closed_loop(ctrl, _free_sim(planned), plan.x, plan.problem.prefix)
    log = simulate(arm, plan.problem.prefix[-1], np.zeros(2), u, tau=tau)
    assert ctrl.calls == list(range(plan.problem.T))
    np.testing.assert_allclose(res.q, log.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.u, u)
    np.testing.assert_allclose(res.plan_u, u)
    assert res.q.shape == (plan.problem.T + 1, 2) and res.times_fine.shape == (501,)
    np.testing.assert_allclose(res.ee, arm.forward_kinematics(res.q))
    np.testing.assert_allclose(res.plan_at_instants[1:], plan.x)


def test_task_cost_of_the_plan_itself_is_the_plan_cost(planned):
    plan = planned.plan
    q = np.vstack([plan.problem.prefix[-1:], plan.x])
    assert closed_loop_cost(planned.problem, q, np.zeros(2), 0.01) == pytest.approx(
        plan.cost, rel=1e-10)


def test_pid_tracks_the_plan_far_better_than_its_own_feedforward(planned):
    from acmpc_lib.arm.seam import ZeroOrderHoldSeam

    plan, arm = planned.plan, planned.task.config.arm

    def exact():
        return ZeroOrderHoldSeam(arm, None, tau=0.01, mode="exact")

    pid = PIDController.from_plan(arm, plan.x, plan.problem.prefix, 0.01, seam=exact())
    open_loop = PIDController.from_plan(arm, plan.x, plan.problem.prefix, 0.01,
                                        PIDGains(omega=1e-6, integral_time=1e9), seam=exact())
    errs = {}
    for ctrl in (pid, open_loop):
        # without noise the feed-forward alone replays the plan (the seam realises it) ...
        quiet = run_closed_loop(ctrl, _free_sim(planned), plan.x, plan.problem.prefix)
        assert error_to_plan(quiet, "joint", arm).max() < 1e-6
        # ... with torque noise only the feedback keeps the arm on it
        res = run_closed_loop(ctrl, _free_sim(planned, noise_sigma=25.0, seed=1), plan.x,
                              plan.problem.prefix)
        errs[ctrl] = error_to_plan(res, "joint", arm)
    assert errs[pid].max() < 0.3 * errs[open_loop].max()
    assert errs[pid][-1] < 0.02  # rad, at the end of the task


def test_pid_stiffer_gains_track_tighter(planned):
    plan, arm = planned.plan, planned.task.config.arm
    worst = []
    for omega in (10.0, 20.0, 40.0):
        pid = PIDController.from_plan(arm, plan.x, plan.problem.prefix, 0.01,
                                      PIDGains(omega=omega))
        sim = _free_sim(planned, noise_sigma=25.0, seed=3)
        res = run_closed_loop(pid, sim, plan.x, plan.problem.prefix)
        worst.append(error_to_plan(res, "joint", arm).max())
    assert worst[0] > worst[1] > worst[2]


@pytest.mark.parametrize("name", ["aclqr", "acmpc_h2", "acmpc_h5", "acmpc_h10", "replanning",
                                  "pid", "pid_ct"])
def test_noise_free_undisturbed_closed_loop_is_the_plan(planned, name):
    # issue 13.1, on the exact seam: noise 0, no push, nominal table -> cost within 0.1 % of
    # the plan's and the arm within 5e-3 rad of the plan at every control instant
    cfg = scenario_config(1, noise_sigma=0.0, seam="exact")
    run = run_scenario(1, {name: None}, cfg, seed=0, n_jobs=1)
    res, m = run.runs[name][0], run.metrics[name][0]
    assert m.cost == pytest.approx(planned.plan.cost, rel=1e-3)
    assert np.abs(res.q - res.plan_at_instants).max() <= 5e-3
    assert m.fallbacks == 0


def test_pid_schedules_differ_only_in_the_gains(planned):
    from acmpc_lib.studies.scenarios import make_controller

    cfg = scenario_config(1)
    plain, ct = make_controller("pid", planned, cfg), make_controller("pid_ct", planned, cfg)
    np.testing.assert_allclose(plain.feedforward, ct.feedforward)
    # plain: one constant diagonal matrix; computed torque: the full M along the plan
    assert np.allclose(plain.inertia, plain.inertia[0]) and plain.inertia[0, 0, 1] == 0
    arm = planned.task.config.arm
    np.testing.assert_allclose(ct.inertia, arm.mass_matrix(ct.reference[:-1]))


def test_psd_cost_to_go_clips_only_negative_directions(planned):
    V = planned.cost_to_go.V
    for t in range(V.shape[0]):
        assert np.linalg.eigvalsh(V[t])[0] >= -1e-12
    fixed, worst = psd_cost_to_go(planned.cost_to_go)
    assert worst == pytest.approx(0.0, abs=1e-12)  # already PSD: nothing to clip
    np.testing.assert_allclose(fixed.V, V, atol=1e-12)


def test_seeds_are_reproducible_and_differ(planned):
    cfg = scenario_config(3)
    a = run_scenario(3, {"pid": None}, cfg, seed=5, seeds=2, n_jobs=1)
    b = run_scenario(3, {"pid": None}, cfg, seed=5, seeds=2, n_jobs=1)
    np.testing.assert_array_equal(a.runs["pid"][0].q, b.runs["pid"][0].q)
    assert not np.allclose(a.runs["pid"][0].q, a.runs["pid"][1].q)
    assert [r.info["seed"] for r in a.runs["pid"]] == [5, 6]


def test_parallel_runs_match_sequential_ones(planned):
    cfg = scenario_config(1)
    seq = run_scenario(1, {"pid": None}, cfg, seed=0, seeds=2, n_jobs=1)
    par = run_scenario(1, {"pid": None}, cfg, seed=0, seeds=2, n_jobs=2)
    for r_seq, r_par in zip(seq.runs["pid"], par.runs["pid"], strict=True):
        np.testing.assert_allclose(r_seq.q, r_par.q, atol=1e-12)


def test_a_callers_compiled_steps_serve_several_runs_and_change_nothing(planned):
    """The cvxpy back-end with one caller-owned CompiledSteps for two scenarios: the second
    compiles nothing new, and its run is bit for bit the one that compiles its own."""
    from acmpc_lib.errors import ProblemDefinitionError
    from acmpc_lib.mpc import CompiledSteps

    names = {"acmpc_h2": 2}
    cache = CompiledSteps()
    run_scenario(1, names, scenario_config(1, backend="cvxpy", noise_sigma=0.0), n_jobs=1,
                 planned=planned, compiled=cache)
    compiled_once = len(cache.problems)
    cfg3 = scenario_config(3, backend="cvxpy", noise_sigma=0.0)
    shared = run_scenario(3, names, cfg3, n_jobs=1, planned=planned, compiled=cache)
    assert compiled_once > 0 and len(cache.problems) == compiled_once
    own = run_scenario(3, names, cfg3, n_jobs=1, planned=planned)
    np.testing.assert_array_equal(shared.runs["acmpc_h2"][0].u, own.runs["acmpc_h2"][0].u)
    with pytest.raises(ProblemDefinitionError, match="compiled must be a CompiledSteps"):
        run_scenario(1, names, scenario_config(1, backend="cvxpy"), n_jobs=1, planned=planned,
                     compiled={})


def test_cli_json_shape_one_and_several_seeds(capsys):
    assert main(["scenario", "3", "--json", "--controllers", "pid,aclqr", "--jobs", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"scenario", "plan_cost", "params", "controllers", "seed_status"}
    assert out["scenario"] == 3 and set(out["controllers"]) == {"pid", "aclqr"}
    assert {k for k in out["controllers"]["pid"] if not k.endswith("_reason")} == \
        set(METRIC_NAMES)
    assert main(["scenario", "3", "--json", "--controllers", "pid", "--seeds", "2",
                 "--jobs", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["params"]["seeds"] == [0, 1]
    assert set(out["controllers"]["pid"]["eta_c"]) == {"mean", "std"}


def test_cli_noise_sigma_pid_omega_plan_cost_and_plan_error(capsys, planned):
    assert main(["scenario", "3", "--json", "--controllers", "pid,aclqr", "--jobs", "1",
                 "--noise-sigma", "0"]) == 0
    quiet = json.loads(capsys.readouterr().out)
    assert quiet["params"]["noise_sigma"] == 0.0
    assert quiet["plan_cost"] == pytest.approx(planned.plan.cost, rel=1e-12)
    # the push moves every controller off its plan, the PID least far
    errs = {k: v["max_plan_error_rad"] for k, v in quiet["controllers"].items()}
    assert all(e > 0.01 for e in errs.values())
    assert main(["scenario", "1", "--json", "--jobs", "1", "--noise-sigma", "0",
                 "--seam", "exact"]) == 0
    nominal = json.loads(capsys.readouterr().out)["controllers"]["acmpc"]
    assert nominal["max_plan_error_rad"] < 5e-3
    assert nominal["cost"] == pytest.approx(planned.plan.cost, rel=1e-3)
    # default noise: 25 N m, and it moves the arm off the plan
    assert main(["scenario", "1", "--json", "--jobs", "1"]) == 0
    noisy = json.loads(capsys.readouterr().out)
    assert noisy["params"]["noise_sigma"] == 25.0
    assert noisy["controllers"]["acmpc"]["max_plan_error_rad"] > 10 * nominal[
        "max_plan_error_rad"]
    # a softer PID lets the push carry the arm further from the plan
    assert main(["scenario", "3", "--json", "--controllers", "pid", "--jobs", "1",
                 "--noise-sigma", "0", "--pid-omega", "15"]) == 0
    soft = json.loads(capsys.readouterr().out)
    assert soft["params"]["pid_omega"] == 15.0
    assert soft["controllers"]["pid"]["max_plan_error_rad"] > errs["pid"]
    for bad in (["--noise-sigma", "-1"], ["--noise-sigma", "nan"], ["--pid-omega", "0"]):
        assert main(["scenario", "1", "--json", *bad]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and "must be" in err


def test_cli_rejects_unknown_controllers(capsys):
    assert main(["scenario", "3", "--json", "--controllers", "nope"]) == 2
    assert "no controller" in capsys.readouterr().err


# ------------------------------------------------------ per-seed status (issue 17.4)
def _diverging_on(monkeypatch, bad_seeds: set[int]) -> None:
    """Make the simulator of the listed seeds diverge at control step 3."""
    import acmpc_lib.studies.scenarios as sc
    from acmpc_lib.errors import SimulationDivergedError

    real = sc.make_simulator

    def make(planned, config, seed):
        sim = real(planned, config, seed)
        if seed in bad_seeds:
            step = sim.make_step

            def failing(u):
                if len(sim._inputs) == 3:
                    raise SimulationDivergedError("test divergence", term="Simulator",
                                                  time_step=3)
                return step(u)

            sim.make_step = failing
        return sim

    monkeypatch.setattr(sc, "make_simulator", make)


def test_a_diverging_seed_is_reported_and_the_others_are_kept(planned, monkeypatch):
    cfg = scenario_config(1)
    alone = {s: run_scenario(1, {"pid": None}, cfg, seed=s, seeds=1, n_jobs=1).metrics["pid"][0]
             for s in (0, 2)}
    _diverging_on(monkeypatch, {1})
    run = run_scenario(1, {"pid": None}, cfg, seed=0, seeds=3, n_jobs=1)
    assert set(run.failures["pid"]) == {1} and "test divergence" in run.failures["pid"][1]
    assert [r.info["seed"] for r in run.runs["pid"]] == [0, 2]
    def untimed(m):
        return {k: v for k, v in m.as_dict().items() if k != "max_step_time_s"}

    # the others, exactly as when run alone (timing aside)
    assert [untimed(m) for m in run.metrics["pid"]] == [untimed(alone[0]), untimed(alone[2])]
    out = run.to_json()
    assert [e["status"] for e in out["seed_status"]["pid"]] == ["ok", "failed", "ok"]
    assert "test divergence" in out["seed_status"]["pid"][1]["error"]
    assert out["controllers"]["pid"]["cost"]["mean"] == pytest.approx(
        np.mean([alone[0].cost, alone[2].cost]), rel=1e-12)


def test_when_every_seed_fails_the_error_is_raised(planned, monkeypatch):
    from acmpc_lib.errors import ACMPCError

    _diverging_on(monkeypatch, {0, 1})
    with pytest.raises(ACMPCError, match="every run failed.*test divergence"):
        run_scenario(1, {"pid": None}, scenario_config(1), seed=0, seeds=2, n_jobs=1)


def test_undefined_settling_time_is_null_with_a_reason_in_the_json(capsys):
    assert main(["scenario", "1", "--json", "--controllers", "acmpc", "--tolerance", "1e-9",
                 "--jobs", "1"]) == 0
    m = json.loads(capsys.readouterr().out)["controllers"]["acmpc"]
    assert m["t_b"] is None and m["eta_c"] is None
    assert m["t_b_reason"] == "never within the band before the end"
    assert "never within the band" in m["eta_c_reason"]
    assert all(v is not None for k, v in m.items()
               if k not in ("t_b", "eta_c") and not k.endswith("_reason"))


def test_each_planned_task_is_the_callers_own():
    """No plan is kept between calls: changing one caller's plan changes nobody else's."""
    from acmpc_lib.studies.scenarios import planned_task

    mine, yours = planned_task(0.025), planned_task(0.025)
    assert mine is not yours and mine.plan.x is not yours.plan.x
    assert np.array_equal(mine.plan.x, yours.plan.x)  # the same deterministic plan
    mine.plan.x[:] = 0.0
    assert np.array_equal(yours.plan.x, planned_task(0.025).plan.x)
