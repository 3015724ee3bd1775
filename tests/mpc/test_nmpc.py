"""Tests of the nonlinear MPC step (acmpc_lib.mpc.nmpc): same problem as the plan and as
ACMPC's step, first-order agreement with ACMPC, caps and the counted fallback.

Expected values come from other methods: the plan's own KOMO problem (cost, violation), the
offline plan, ACMPC's QP iterated to a Gauss-Newton SQP fixed point, and the first-order
sensitivity of the step predicted from the curvature the QP drops.
"""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest

from acmpc_lib.errors import FallbackWarning, ProblemDefinitionError
from acmpc_lib.mpc import ACMPC, MPCConfig
from acmpc_lib.mpc.nmpc import NMPC, NMPCOptions, sliding_symbolic
from acmpc_lib.studies.scenarios import planned_task
from acmpc_lib.studies.shooting import forward_shoot

TIGHT = NMPCOptions(tol=1e-12)


@pytest.fixture(scope="module")
def planned():
    return planned_task(0.025)


def _nmpc(planned, H, options=TIGHT, **cfg):
    return NMPC(planned.plan, planned.cost_to_go, MPCConfig(H=H, **cfg), options=options,
                symbolic=sliding_symbolic(planned.task.config))


def _prefix(planned, t):
    return planned.problem.extended(planned.plan.x)[t:t + planned.problem.k]


def _slope(eps, err):
    return float(np.polyfit(np.log(eps), np.log(err), 1)[0])


DIRECTION = np.array([[0.3, -0.5], [1.0, 0.2]])  # a prefix disturbance (k, n) [rad]


# ---------------------------------------------------------------------- same problem
@pytest.fixture(scope="module")
def full_horizon(planned):
    """NMPC with H = T, set up once for the two tests below (its set-up builds one IPOPT
    solver per step structure, 50 of them: about 3 s)."""
    return _nmpc(planned, planned.problem.T).setup()


def test_step_objective_is_the_task_cost_and_violation(planned, full_horizon):
    """With H = T at t = 0 the step's stage parts are problem (5.5) itself, at any x."""
    problem = planned.problem
    ctrl = full_horizon
    rng = np.random.default_rng(4)
    for scale in (0.0, 0.05, 0.3):
        x = planned.plan.x + scale * rng.standard_normal(planned.plan.x.shape)
        parts = ctrl.step_cost_parts(0, problem.prefix, x)
        assert parts["acceleration"] + parts["pull_to_table"] == pytest.approx(
            problem.cost(x), rel=1e-12, abs=1e-14)
        assert parts["violation"] == pytest.approx(problem.constraint_violation(x),
                                                   rel=1e-10, abs=1e-14)
        assert "cost_to_go" not in parts  # shrinking horizon: no terminal, no tube


def test_full_horizon_shooting_reproduces_the_plan(planned, full_horizon):
    """NMPC with H = T solves the plan's own problem at every step: shooting = the plan."""
    res = forward_shoot(full_horizon)
    assert res.fallbacks == 0
    assert abs(res.cost / planned.plan.cost - 1.0) < 1e-8
    assert np.max(np.abs(res.x - planned.plan.x)) < 1e-4
    assert res.max_constraint_violation < 1e-9


def test_gauss_newton_sqp_on_the_acmpc_qp_converges_to_the_nmpc_step(planned):
    """ACMPC's QP re-linearised to convergence (a Gauss-Newton SQP) solves the same NLP."""
    H = 10
    sqp = ACMPC(planned.plan, planned.cost_to_go,
                MPCConfig(H=H, backend="clarabel", sqp_iterations=60, sqp_tolerance=1e-12))
    nmpc = _nmpc(planned, H)
    for t in (3, 20, 40):  # before contact, sliding, shrinking horizon
        prefix = _prefix(planned, t) + 0.02 * DIRECTION
        a, b = sqp.make_step(t, prefix), nmpc.make_step(t, prefix)
        assert a.sqp_iterations < 60 and not b.used_fallback
        np.testing.assert_allclose(a.prediction, b.prediction, atol=1e-6)


# ---------------------------------------------------------------------- first order
def _difference(planned, t, H, eps):
    cfg = {"backend": "clarabel"}
    acmpc = ACMPC(planned.plan, planned.cost_to_go, MPCConfig(H=H, **cfg))
    nmpc = _nmpc(planned, H, **cfg)
    pre = _prefix(planned, t)
    return np.array([nmpc.make_step(t, pre + e * DIRECTION).x
                     - acmpc.make_step(t, pre + e * DIRECTION).x for e in eps]), acmpc


def test_before_contact_the_first_order_difference_is_the_dropped_curvature(planned):
    """Before contact the QP differs from the NLP only by Gauss-Newton's dropped term
    ``2 xi D_c grad^2 D_c``: the step difference is eps times the sensitivity difference
    this curvature predicts, up to O(eps^2)."""
    t, H = 0, 5
    eps = np.array([0.0, 1e-2, 2e-2, 4e-2, 8e-2])
    D, acmpc = _difference(planned, t, H, eps)
    delta = D[1:] - D[0]
    pre = _prefix(planned, t)
    qp0, qp1 = acmpc.step_qp(t, pre), acmpc.step_qp(t, pre + DIRECTION)
    nx = qp0.n_x
    P = qp0.P.toarray()[:nx, :nx]
    B = qp1.q[:nx] - qp0.q[:nx]  # the prefix enters q linearly
    cfg, arm = planned.task.config, planned.task.config.arm
    Hn = P.copy()
    for j in range(H):
        x = planned.plan.x[t + j]
        assert arm.table_distance(x, cfg.table_height) > 1e-3  # no contact in the horizon
        Hn[2 * j:2 * j + 2, 2 * j:2 * j + 2] += (
            2 * cfg.xi * arm.table_distance(x, cfg.table_height)
            * arm.table_distance_hessian(x))
    predicted = (np.linalg.solve(P, B) - np.linalg.solve(Hn, B))[:2]
    assert np.linalg.norm(predicted) > 1e-4  # the first-order difference is not zero
    residual = np.linalg.norm(delta - eps[1:, None] * predicted, axis=1)
    first = np.linalg.norm(delta, axis=1)
    assert _slope(eps[1:], first) == pytest.approx(1.0, abs=0.15)
    assert _slope(eps[1:], residual) > 1.5  # O(eps^2) (higher orders blur the fit)
    assert residual[0] < 0.02 * first[0]


def test_in_the_sliding_phase_the_steps_agree_to_first_order(planned):
    """On the sliding phase D_c(x*) = 0, so Gauss-Newton is exact at the plan and the step
    difference shrinks quadratically with the disturbance (log-log slope about 2)."""
    c = planned.task.contact
    dist = c.distance
    H = 10
    runs = [s for s in range(c.first_contact_step, c.last_contact_step - H + 2)
            if np.all(np.abs(dist[s:s + H]) < 1e-5)]
    assert runs, "the plan has a sliding phase of H steps"
    t = runs[0]
    eps = np.array([0.0, 1e-3, 2e-3, 5e-3, 1e-2])
    D, _ = _difference(planned, t, H, eps)
    err = np.linalg.norm(D[1:] - D[0], axis=1)
    assert _slope(eps[1:], err) > 1.7


# ---------------------------------------------------------------------- caps, fallback
def test_fallback_is_counted_warned_and_is_the_acmpc_step(planned):
    H, steps = 5, 4
    nmpc = _nmpc(planned, H, options=NMPCOptions(max_iter=1), backend="clarabel")
    acmpc = ACMPC(planned.plan, planned.cost_to_go, MPCConfig(H=H, backend="clarabel"))
    for t in range(steps):
        prefix = _prefix(planned, t) + 0.01 * DIRECTION
        with pytest.warns(FallbackWarning, match="IPOPT"):
            r = nmpc.make_step(t, prefix)
        assert r.used_fallback and "Maximum_Iterations_Exceeded" in r.status
        np.testing.assert_allclose(r.x, acmpc.make_step(t, prefix).x, atol=1e-10)
    st = nmpc.stats
    assert st.fallback_count == steps and st.used_fallback.all()
    nmpc.reset()
    assert nmpc.stats.fallback_count == 0


def test_uncapped_steps_do_not_fall_back(planned):
    nmpc = _nmpc(planned, 5, options=NMPCOptions())
    with warnings.catch_warnings():
        warnings.simplefilter("error", FallbackWarning)
        r = nmpc.make_step(0, _prefix(planned, 0) + 0.01 * DIRECTION)
    assert not r.used_fallback and r.iterations <= NMPCOptions().max_iter


def test_setup_builds_every_structure_once_and_steps_only_set_parameters(planned,
                                                                         monkeypatch):
    H, T = 5, planned.problem.T
    nmpc = _nmpc(planned, H).setup()
    assert len(nmpc._nlps) == H + 1  # the full horizon plus one per shrinking length
    monkeypatch.setattr(ca, "nlpsol", lambda *a, **k: pytest.fail("built in make_step"))
    for t in (0, 1, T - H, T - 1):
        assert not nmpc.make_step(t, _prefix(planned, t)).used_fallback


# ---------------------------------------------------------------------- errors
def test_missing_or_wrong_symbolic_twin_is_explained(planned):
    plan, ctg = planned.plan, planned.cost_to_go
    with pytest.raises(ProblemDefinitionError, match="table"):
        NMPC(plan, ctg, MPCConfig(H=3))
    bad = sliding_symbolic(planned.task.config)
    bad["table"] = lambda w: -bad["pull_to_table"](w) + 0.01  # a table 1 cm too high
    with pytest.raises(ProblemDefinitionError, match="differs"):
        NMPC(plan, ctg, MPCConfig(H=3), symbolic=bad).setup()


@pytest.mark.parametrize("kw", [{"max_iter": -1}, {"max_iter": 2.5}, {"tol": 0.0},
                                {"max_wall_time_s": float("nan")}])
def test_bad_options_are_rejected(kw):
    with pytest.raises(ProblemDefinitionError):
        NMPCOptions(**kw)


# ---------------------------------------------------------------------- any arm (issue 27)
@pytest.mark.parametrize("name", ["two-link", "three-link-planar", "ur5"])
def test_the_casadi_contact_point_is_pinocchios(name):
    """The CasADi chain of placements and joint rotations gives pinocchio's contact point and
    its Jacobian (CasADi's algorithmic derivative against ``getFrameJacobian``) at 30 random
    configurations."""
    pytest.importorskip("pinocchio", reason="pin is pinned in environment.txt")
    from acmpc_lib.arm.pinocchio_arm import course_robot
    from acmpc_lib.mpc.nmpc import casadi_contact_point

    arm = course_robot(name)
    q = ca.SX.sym("q", arm.n)
    p = casadi_contact_point(arm, q)
    f = ca.Function("p", [q], [p, ca.jacobian(p, q)])
    for x in np.random.default_rng(7).uniform(-np.pi, np.pi, (30, arm.n)):
        value, jac = (np.array(v) for v in f(x))
        np.testing.assert_allclose(value.ravel(), arm.forward_kinematics(x), rtol=0, atol=1e-14)
        np.testing.assert_allclose(jac, arm.jacobian(x), rtol=0, atol=1e-13)


def test_nmpc_on_the_three_link_arm_tracks_its_plan_like_acmpc():
    """NMPC (H = 5) on the three-link planar arm, noise-free: no fallback, and its closed
    loop costs what ACMPC's does to 0.1 % (the plan is the fixed point of both)."""
    pytest.importorskip("pinocchio", reason="pin is pinned in environment.txt")
    from acmpc_lib.arm.pinocchio_arm import course_robot
    from acmpc_lib.studies.scenarios import plan_task, run_scenario, scenario_config
    from acmpc_lib.tasks.sliding import initial_guesses
    from acmpc_lib.tasks.three_link import three_link_task

    config = three_link_task(course_robot("three-link-planar"))
    planned = plan_task(config, {"straight_line": initial_guesses(config)["straight_line"]})
    run = run_scenario(1, {"nmpc_h5": 5, "acmpc_h5": 5}, scenario_config(1, noise_sigma=0.0),
                       n_jobs=1, planned=planned)
    n, a = run.metrics["nmpc_h5"][0], run.metrics["acmpc_h5"][0]
    assert n.fallbacks == 0 and a.fallbacks == 0
    assert abs(n.cost / a.cost - 1) < 1e-3


def test_an_arm_without_a_casadi_twin_is_explained():
    class Other:  # an arm model the library has no CasADi kinematics for
        n, dim = 2, 2

    config = type("C", (), {"arm": Other(), "table_height": 0.0})()
    with pytest.raises(ProblemDefinitionError, match="CasADi twin"):
        sliding_symbolic(config)
